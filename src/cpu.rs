//! What the CPU can do, asked of std at run time (std caches the answer): the vector
//! kernels (`nn::lanes`, `nn::fused`, `vehicle::lanes`) choose their AVX build with it.

/// Whether the CPU has AVX (always false off x86-64).
pub fn has_avx() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
