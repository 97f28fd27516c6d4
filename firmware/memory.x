/* mps2-an386 (Cortex-M4F) as QEMU models it: ZBT SSRAM1 at 0x0000_0000 (4 MiB, holds the
   image, read-write in QEMU, used as flash here) and ZBT SSRAM2/3 at 0x2000_0000 (4 MiB).
   Checked with `info mtree` in the QEMU monitor (mps.ssram1, mps.ssram23). The stack starts at
   the top of RAM (cortex-m-rt's default _stack_start). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
