//! Eight lanes: each lane value one AVX-512 register (`avx512f`, `avx512dq` and `avx512vl`,
//! chosen at run time where the processor has them), with 32 registers, so that the solve's
//! live values fit (on AVX2, eight lanes took two registers per value and spilled:
//! docs/benchmarks.md).

width_module!(
    $,
    8,
    64,
    "avx512f,avx512dq,avx512vl",
    "avx512f",
    "avx512dq",
    "avx512vl"
);
