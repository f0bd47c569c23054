//! Which compute kernels tract runs a model with, and so which bits it gives. tract picks
//! matrix and activation kernels by the CPU's instruction set (AVX2+FMA here, AVX-512
//! elsewhere), and each sums in its own order: the same model and inputs give results
//! that differ in the last bits between CPUs, enough to move a closed-loop episode's
//! sixth digit. `exact` takes every optional instruction set out of tract's pool (its
//! `TRACT_CPU_ISA` knob), leaving the architecture's baseline kernels, which every CPU
//! of the architecture runs alike. ONNX Runtime has no such switch: its runs record
//! its name, and are reproducible on one kind of CPU only.

use tract_onnx::tract_core::internal::tract_linalg::isa;
use tract_onnx::tract_core::knobs;

/// The optional instruction sets of this architecture, as tract names them.
#[cfg(target_arch = "x86_64")]
const OPTIONAL: &str =
    "-avx,-avx2,-fma,-f16c,-avx512f,-avx512vnni,-avx512fp16,-avxvnni,-amx-int8,-amx-bf16";
#[cfg(target_arch = "aarch64")]
const OPTIONAL: &str = "-fp16,-dotprod,-sve2,-sme,-sme2,-apple-amx";
#[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
const OPTIONAL: &str = "";

/// How `run.toml` names exact kernels.
pub const EXACT: &str = "exact";

/// Choose tract's kernels for this process, before any model loads: `exact` (baseline
/// only) or the CPU's own. Returns what `run.toml` records: `exact`, or `native ` and
/// the instruction sets in use (e.g. `native x86_64,avx,avx2,fma,f16c`).
pub fn select(exact: bool) -> Result<String, String> {
    if exact {
        knobs::set_str("TRACT_CPU_ISA", OPTIONAL);
    }
    let set = isa::native();
    if !exact {
        return Ok(format!("native {set:?}"));
    }
    let optional = (set.iter().map(|i| i.name()))
        .any(|n| !matches!(n, "x86_64" | "aarch64" | "arm" | "riscv64" | "wasm32"));
    if !optional {
        Ok(EXACT.to_string())
    } else {
        Err(format!(
            "exact kernels were asked for after tract chose its kernels ({set:?}): choose them before a model loads"
        ))
    }
}
