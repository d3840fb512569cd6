//! What the CPU can do, asked of std at run time (std caches the answer): the vector
//! kernels choose their builds with it: AVX for inference (`nn::lanes`) and physics
//! (`vehicle::lanes`), AVX2 + FMA for training (`nn::fused`).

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

/// Whether the CPU has AVX2 and FMA (always false off x86-64).
pub fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
