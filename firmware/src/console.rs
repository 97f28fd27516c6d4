//! Line output over semihosting (one host write a line) and the exit status.

use core::fmt::{self, Write};
use cortex_m_semihosting::{debug, hio};

/// A line buffer; longer lines are cut (and marked with `~`).
pub struct Line {
    buf: [u8; 256],
    len: usize,
    cut: bool,
}

impl Default for Line {
    fn default() -> Self {
        Self::new()
    }
}

impl Line {
    /// An empty line.
    pub const fn new() -> Self {
        Self {
            buf: [0; 256],
            len: 0,
            cut: false,
        }
    }

    /// The line with its newline; a cut line ends in `~` and the newline.
    fn finish(&mut self) -> &[u8] {
        let n = self.buf.len();
        if self.len >= n {
            self.cut = true;
            self.len = n - 1;
        }
        if self.cut {
            self.len = self.len.min(n - 2);
            if let Some(b) = self.buf.get_mut(self.len) {
                *b = b'~';
            }
            self.len += 1;
        }
        if let Some(b) = self.buf.get_mut(self.len) {
            *b = b'\n';
        }
        self.buf.get(..self.len + 1).unwrap_or(&[])
    }
}

impl Write for Line {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        for b in s.bytes() {
            match self.buf.get_mut(self.len) {
                Some(slot) => {
                    *slot = b;
                    self.len += 1;
                }
                None => self.cut = true,
            }
        }
        Ok(())
    }
}

/// The host's standard output, or nothing when no semihosting host is attached.
pub struct Console {
    out: Option<hio::HostStream>,
}

impl Console {
    /// Opens the host's standard output.
    pub fn open() -> Self {
        Self {
            out: hio::hstdout().ok(),
        }
    }

    /// Writes one formatted line (a newline is added).
    pub fn line(&mut self, args: fmt::Arguments<'_>) {
        let mut l = Line::new();
        let _ = l.write_fmt(args);
        self.send(&mut l);
    }

    /// Writes a line built piece by piece (a newline is added).
    pub fn send(&mut self, l: &mut Line) {
        if let Some(out) = self.out.as_mut() {
            let _ = out.write_all(l.finish());
        }
    }
}

/// Ends the QEMU run: exit status 0 when `ok`, 1 otherwise.
pub fn exit(ok: bool) -> ! {
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    // Only reached without a semihosting host.
    loop {
        cortex_m::asm::wfi();
    }
}

/// Reports a panic and ends the run with failure (for the binaries' panic handlers).
pub fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    let mut c = Console::open();
    c.line(format_args!("PANIC: {info}"));
    exit(false)
}
