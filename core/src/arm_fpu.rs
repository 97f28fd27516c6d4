//! The FPU's square root on hard-float Arm targets (Cortex-M4F and the like).
//!
//! `asm!` cannot name FPU registers on stable Rust for Arm (the `vfp2` target feature is
//! unstable), but the assembler accepts the instruction in a leaf function that follows the
//! hard-float AAPCS: argument and result in s0. Two instructions instead of libm's software
//! square root (about 50); both are correctly rounded, so results agree bit for bit.
#![allow(unsafe_code)]

extern "C" {
    fn grasp_core_vsqrtf(x: f32) -> f32;
}

/// The correctly rounded square root, by `vsqrt.f32`.
#[inline(always)]
pub(crate) fn sqrt_f32(x: f32) -> f32 {
    // SAFETY: `grasp_core_vsqrtf` below reads s0, writes s0 and returns; it touches no memory
    // and no other register. The `eabihf` ABI guarantees the FPU it runs on.
    unsafe { grasp_core_vsqrtf(x) }
}

core::arch::global_asm!(
    ".section .text.grasp_core_vsqrtf,\"ax\",%progbits",
    ".global grasp_core_vsqrtf",
    ".type grasp_core_vsqrtf,%function",
    ".fpu vfpv2",
    ".thumb_func",
    "grasp_core_vsqrtf:",
    "vsqrt.f32 s0, s0",
    "bx lr",
    ".size grasp_core_vsqrtf, . - grasp_core_vsqrtf",
);
