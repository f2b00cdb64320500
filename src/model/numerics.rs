//! Numerics: what besides a libtorch stage's recipe decides its bytes, and how a worker pins it.
//!
//! libtorch picks its kernels by the CPU at hand and splits its sums by its thread count, so
//! the same recipe gives other last bits on another machine or with another `-j`, and a
//! training amplifies those bits into other weights and other tables. Each of the three
//! libraries in the PyTorch wheel has its own switch (measured on PyTorch 2.11.0: each one
//! alone changes the bytes; see docs/numerics.md):
//! - ATen's own vectorised kernels (softmax, reductions, elementwise, the optimiser) dispatch
//!   on `ATEN_CPU_CAPABILITY` (default, avx2, avx512);
//! - oneDNN's convolutions JIT-compile for the best ISA up to `ONEDNN_MAX_CPU_ISA`;
//! - MKL's GEMM (the fully connected layers) follows `MKL_CBWR`: only its `COMPATIBLE` branch
//!   runs the same code on Intel and AMD (a requested `AVX2` branch is ignored on AMD, whose
//!   MKL reports `CNR:AUTO`);
//! - all of them split work over the intra-op threads.
//!
//! [`Mode::Exact`] (the default) pins every one of them to what every x86-64 CPU of the
//! project has (AVX2 with FMA) and the thread count to [`EXACT_THREADS`], and runs the fully
//! connected layers through oneDNN's inner product instead of MKL (`Gqcnn::linear`: MKL's
//! `COMPATIBLE` branch stays pinned for whatever else calls MKL, but is too slow for the
//! fine-tune's GEMMs), so that its bytes depend on the key alone. [`Mode::Fast`] lets the machine do its best (its widest ISA,
//! bfloat16 convolutions where the CPU has them, a GPU, all cores) and puts that class into the
//! key instead, so that two machines' different bytes never share one.

use std::collections::BTreeSet;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

use super::device::{Device, DeviceSetting, driver_present};
pub use crate::numerics::Mode;

/// Intra-op threads of every exact-mode libtorch stage: part of the recipe, so that a 16-core
/// node splits its sums as a 2-core laptop does. Two is what this project's machines have.
pub const EXACT_THREADS: usize = 2;

/// The instruction sets that change libtorch's kernels, in oneDNN's words.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Isa {
    /// x86-64 without AVX2 and FMA (or another architecture): libtorch's generic kernels.
    Baseline,
    Avx2,
    /// AVX-512 (F, BW, VL, DQ): oneDNN's `avx512_core`.
    Avx512,
    /// AVX-512 with bfloat16 dot products.
    Avx512Bf16,
    /// Intel AMX tiles for bfloat16.
    Amx,
}

impl Isa {
    /// The best ISA among Linux's `/proc/cpuinfo` flags.
    pub fn from_flags(flags: &BTreeSet<String>) -> Isa {
        let has = |f: &str| flags.contains(f);
        let avx512 = ["avx512f", "avx512bw", "avx512vl", "avx512dq"]
            .iter()
            .all(|f| has(f));
        if avx512 && has("amx_bf16") && has("amx_tile") {
            Isa::Amx
        } else if avx512 && has("avx512_bf16") {
            Isa::Avx512Bf16
        } else if avx512 {
            Isa::Avx512
        } else if has("avx2") && has("fma") {
            Isa::Avx2
        } else {
            Isa::Baseline
        }
    }

    /// This machine's.
    pub fn of_this_machine() -> Isa {
        Isa::from_flags(&cpu_flags())
    }

    fn has_bf16(self) -> bool {
        matches!(self, Isa::Avx512Bf16 | Isa::Amx)
    }
}

/// The flags of the first processor in `/proc/cpuinfo` (none where there is no such file).
fn cpu_flags() -> BTreeSet<String> {
    let text = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    text.lines()
        .find_map(|l| l.strip_prefix("flags"))
        .and_then(|rest| rest.split_once(':'))
        .map(|(_, flags)| flags.split_whitespace().map(str::to_string).collect())
        .unwrap_or_default()
}

/// The CPU's vendor as `cpuid` tells it, which is what the libraries read (`/proc/cpuinfo` is
/// the kernel's, the host's under an emulator): "AuthenticAMD", "GenuineIntel".
pub fn cpu_vendor() -> String {
    #[cfg(target_arch = "x86_64")]
    {
        let r = std::arch::x86_64::__cpuid(0);
        [r.ebx, r.edx, r.ecx]
            .iter()
            .flat_map(|w| w.to_le_bytes())
            .map(char::from)
            .collect()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        "not x86-64".to_string()
    }
}

/// The element type of the convolutions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    Fp32,
    /// bfloat16 convolutions (oneDNN's AMX or AVX512-BF16 kernels), fp32 everywhere else.
    Bf16,
}

/// The numerics class a libtorch stage runs under: with the recipe, everything that decides
/// its bytes. Part of the stage's key and of the job the worker runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Numerics {
    pub mode: Mode,
    pub device: Device,
    /// The widest instruction set the kernels may use.
    pub isa: Isa,
    pub precision: Precision,
    /// libtorch's intra-op threads.
    pub threads: usize,
}

/// Set in a worker that re-executed itself to pin its environment, so that it does so once.
const REEXEC_ENV: &str = "ORCHESTRATE_NUMERICS_PINNED";

impl Numerics {
    /// Exact numerics: the same class on every machine.
    pub const EXACT: Numerics = Numerics {
        mode: Mode::Exact,
        device: Device::Cpu,
        isa: Isa::Avx2,
        precision: Precision::Fp32,
        threads: EXACT_THREADS,
    };

    /// The class `mode` means on this machine for work that may run on `device`. Exact runs on
    /// the CPU whatever the device says (a GPU's sums are its own); `device: cuda` therefore
    /// needs `numerics: fast`, which `orchestrate check` says before any run.
    pub fn resolve(mode: Mode, device: DeviceSetting) -> Result<Numerics> {
        match mode {
            Mode::Exact => {
                if device == DeviceSetting::Cuda {
                    bail!(
                        "device: cuda with numerics: exact; a GPU's sums are not bit for bit a \
                         CPU's: set `numerics: fast` to train on the GPU"
                    );
                }
                Ok(Numerics::EXACT)
            }
            Mode::Fast => Ok(Numerics::fast_here(
                device == DeviceSetting::Cuda
                    || (device == DeviceSetting::Auto && driver_present()),
                Isa::of_this_machine(),
                std::thread::available_parallelism().map_or(1, usize::from),
            )),
        }
    }

    /// Fast numerics on a machine with a GPU or not, of `isa` and `cores`.
    fn fast_here(gpu: bool, isa: Isa, cores: usize) -> Numerics {
        let device = if gpu { Device::Cuda } else { Device::Cpu };
        Numerics {
            mode: Mode::Fast,
            device,
            isa,
            precision: if device == Device::Cpu && isa.has_bf16() {
                Precision::Bf16
            } else {
                Precision::Fp32
            },
            threads: cores,
        }
    }

    /// The environment variables this class is made of (`None`: unset). Each is set, or
    /// removed, before libtorch runs a kernel: the libraries read them once, at their first use.
    pub fn environment(&self) -> Vec<(&'static str, Option<String>)> {
        let exact = self.mode == Mode::Exact;
        let pin = |v: &str| exact.then(|| v.to_string());
        let threads = self.threads.to_string();
        vec![
            ("ATEN_CPU_CAPABILITY", pin("avx2")),
            ("ONEDNN_MAX_CPU_ISA", pin("AVX2")),
            ("DNNL_MAX_CPU_ISA", pin("AVX2")),
            ("ONEDNN_DEFAULT_FPMATH_MODE", pin("STRICT")),
            ("MKL_CBWR", pin("COMPATIBLE")),
            // In either mode no library may pick fewer threads than the class says.
            ("MKL_DYNAMIC", Some("FALSE".to_string())),
            ("OMP_DYNAMIC", Some("FALSE".to_string())),
            ("OMP_NUM_THREADS", Some(threads.clone())),
            ("MKL_NUM_THREADS", Some(threads)),
        ]
    }

    /// The variables of the environment `get` reads that differ from this class's.
    fn mismatches(&self, get: impl Fn(&str) -> Option<String>) -> Vec<&'static str> {
        self.environment()
            .into_iter()
            .filter(|(k, want)| get(k) != *want)
            .map(|(k, _)| k)
            .collect()
    }

    /// Whether this machine can run the class, and why not.
    pub fn check_machine(&self) -> Result<()> {
        let isa = Isa::of_this_machine();
        match self.mode {
            Mode::Exact if isa < Isa::Avx2 => bail!(
                "numerics: exact needs AVX2 and FMA, which this CPU lacks; use `numerics: fast`"
            ),
            Mode::Exact => Ok(()),
            Mode::Fast => {
                let here = Numerics::fast_here(self.device == Device::Cuda, isa, self.threads);
                if here != *self {
                    bail!(
                        "this key's fast numerics are {}, but this machine gives {}: a fast key \
                         is made on the machine that builds it (plan the run there, or use \
                         `numerics: exact`)",
                        self.describe(),
                        here.describe()
                    );
                }
                Ok(())
            }
        }
    }

    /// Pins this process's environment to the class, before libtorch runs anything: where a
    /// variable differs, the process executes itself again with the class's environment (the
    /// libraries read theirs once, some while loading). Returns only in a pinned process.
    pub fn enter(&self) -> Result<()> {
        self.check_machine()?;
        let wrong = self.mismatches(|k| std::env::var(k).ok());
        if wrong.is_empty() {
            return Ok(());
        }
        if std::env::var_os(REEXEC_ENV).is_some() {
            bail!(
                "the environment stayed unpinned after re-executing ({})",
                wrong.join(", ")
            );
        }
        use std::os::unix::process::CommandExt as _;
        let exe = std::env::current_exe()?;
        let mut cmd = std::process::Command::new(&exe);
        cmd.args(std::env::args_os().skip(1)).env(REEXEC_ENV, "1");
        for (k, v) in self.environment() {
            match v {
                Some(v) => cmd.env(k, v),
                None => cmd.env_remove(k),
            };
        }
        let err = cmd.exec();
        bail!(
            "cannot re-execute {} to pin its numerics: {err}",
            exe.display()
        )
    }

    /// One line for the log: the mode and what it pinned.
    pub fn describe(&self) -> String {
        let word = |v: serde_json::Value| v.as_str().unwrap_or_default().to_string();
        let env: Vec<String> = self
            .environment()
            .into_iter()
            .map(|(k, v)| format!("{k}={}", v.as_deref().unwrap_or("(unset)")))
            .collect();
        format!(
            "{} numerics: {} {} {}, {} intra-op threads ({})",
            word(serde_json::json!(self.mode)),
            word(serde_json::json!(self.device)),
            word(serde_json::json!(self.isa)),
            word(serde_json::json!(self.precision)),
            self.threads,
            env.join(" ")
        )
    }

    /// The libtorch element type of the convolutions.
    pub fn conv_kind(&self) -> tch::Kind {
        match self.precision {
            Precision::Fp32 => tch::Kind::Float,
            Precision::Bf16 => tch::Kind::BFloat16,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flags(names: &[&str]) -> BTreeSet<String> {
        names.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn the_isa_is_the_best_the_flags_allow() {
        let avx2 = ["avx2", "fma"];
        let avx512 = ["avx2", "fma", "avx512f", "avx512bw", "avx512vl", "avx512dq"];
        assert_eq!(Isa::from_flags(&flags(&["sse4_2"])), Isa::Baseline);
        assert_eq!(Isa::from_flags(&flags(&["avx2"])), Isa::Baseline);
        assert_eq!(Isa::from_flags(&flags(&avx2)), Isa::Avx2);
        assert_eq!(Isa::from_flags(&flags(&avx512)), Isa::Avx512);
        let bf16: Vec<&str> = avx512.iter().copied().chain(["avx512_bf16"]).collect();
        assert_eq!(Isa::from_flags(&flags(&bf16)), Isa::Avx512Bf16);
        let amx: Vec<&str> = bf16
            .iter()
            .copied()
            .chain(["amx_bf16", "amx_tile"])
            .collect();
        assert_eq!(Isa::from_flags(&flags(&amx)), Isa::Amx);
    }

    #[test]
    fn exact_is_one_class_everywhere_and_refuses_a_gpu() {
        for device in [DeviceSetting::Cpu, DeviceSetting::Auto] {
            assert_eq!(
                Numerics::resolve(Mode::Exact, device).unwrap(),
                Numerics::EXACT
            );
        }
        let err = Numerics::resolve(Mode::Exact, DeviceSetting::Cuda).unwrap_err();
        assert!(err.to_string().contains("numerics: fast"), "{err}");
    }

    #[test]
    fn fast_names_the_machine_and_takes_bf16_only_where_the_cpu_has_it() {
        let f = Numerics::fast_here(false, Isa::Amx, 16);
        assert_eq!(
            (f.precision, f.threads, f.device),
            (Precision::Bf16, 16, Device::Cpu)
        );
        assert_eq!(
            Numerics::fast_here(false, Isa::Avx512, 4).precision,
            Precision::Fp32
        );
        let gpu = Numerics::fast_here(true, Isa::Amx, 16);
        assert_eq!((gpu.device, gpu.precision), (Device::Cuda, Precision::Fp32));
        assert_ne!(Numerics::fast_here(false, Isa::Avx2, 2), Numerics::EXACT);
        assert_ne!(
            Numerics::fast_here(false, Isa::Avx2, 2),
            Numerics::fast_here(false, Isa::Avx2, 1)
        );
    }

    #[test]
    fn exact_pins_every_library_and_fast_unpins_them() {
        let exact = Numerics::EXACT;
        let env: std::collections::BTreeMap<_, _> = exact.environment().into_iter().collect();
        assert_eq!(env["ATEN_CPU_CAPABILITY"].as_deref(), Some("avx2"));
        assert_eq!(env["ONEDNN_MAX_CPU_ISA"].as_deref(), Some("AVX2"));
        assert_eq!(env["MKL_CBWR"].as_deref(), Some("COMPATIBLE"));
        assert_eq!(env["OMP_NUM_THREADS"].as_deref(), Some("2"));
        assert_eq!(env.len(), 9);
        // An environment that caps an ISA lower, or sets other threads, is re-pinned.
        let capped = |k: &str| match k {
            "ONEDNN_MAX_CPU_ISA" => Some("SSE41".to_string()),
            other => env[other].clone(),
        };
        assert_eq!(exact.mismatches(capped), vec!["ONEDNN_MAX_CPU_ISA"]);
        assert!(exact.mismatches(|k| env[k].clone()).is_empty());
        let fast = Numerics::fast_here(false, Isa::Avx2, 2);
        assert_eq!(
            fast.mismatches(|k| env[k].clone()),
            vec![
                "ATEN_CPU_CAPABILITY",
                "ONEDNN_MAX_CPU_ISA",
                "DNNL_MAX_CPU_ISA",
                "ONEDNN_DEFAULT_FPMATH_MODE",
                "MKL_CBWR"
            ]
        );
    }

    #[test]
    fn the_log_line_names_the_class_and_every_pin() {
        let line = Numerics::EXACT.describe();
        assert!(
            line.starts_with(
                "exact numerics: cpu avx2 fp32, 2 intra-op threads (ATEN_CPU_CAPABILITY=avx2 "
            ),
            "{line}"
        );
        assert!(line.contains("MKL_CBWR=COMPATIBLE"), "{line}");
        let fast = Numerics::fast_here(false, Isa::Avx512Bf16, 8).describe();
        assert!(
            fast.starts_with("fast numerics: cpu avx512_bf16 bf16, 8 intra-op"),
            "{fast}"
        );
        assert!(fast.contains("ONEDNN_MAX_CPU_ISA=(unset)"), "{fast}");
    }

    #[test]
    fn the_class_reads_back_as_written() {
        let f = Numerics::fast_here(false, Isa::Avx512Bf16, 8);
        let text = serde_json::to_string(&f).unwrap();
        assert_eq!(
            text,
            r#"{"mode":"fast","device":"cpu","isa":"avx512_bf16","precision":"bf16","threads":8}"#
        );
        assert_eq!(serde_json::from_str::<Numerics>(&text).unwrap(), f);
    }
}
