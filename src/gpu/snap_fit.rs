//! Host side of `kernels/snap_fit.wgsl`: the blow-up fits of the runs' curvature histories on
//! the device, once each run has ended, twin of [`SnapDetector::finish`]. Only a [`SnapFit`]
//! (1168 bytes) per run is read back.
//!
//! [`SnapDetector::finish`]: crate::events::snap::SnapDetector::finish

use super::{GpuContext, GpuError};
use crate::events::snap::{BlowUpFit, SnapReport};
use bytemuck::{Pod, Zeroable};

/// Local exponents a [`SnapFit`] holds (`MAX_ALPHA_LOCAL` in the kernel); a run with more is
/// fitted on the host.
pub const MAX_ALPHA_LOCAL: usize = 64;

/// Where one run's history lies. Mirrors `struct FitParams`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct FitParams {
    /// First entry of the run in the history buffer.
    pub hist_offset: u32,
    /// Entries (all of kind [`super::step::HIST_SNAP`], in time order).
    pub n: u32,
    /// Nodes of the tip region of the reversal.
    pub tip_nodes: u32,
    /// First entry of the run in the scratch buffer.
    pub scratch_offset: u32,
    /// Loop trips a dispatch may take per invocation (see [`super::step::SOFTWARE_TRIP_BUDGET`]).
    pub trip_budget: u32,
    /// Padding.
    pub _pad0: u32,
    /// Padding.
    pub _pad1: u32,
    /// Padding.
    pub _pad2: u32,
}
const _: () = assert!(std::mem::size_of::<FitParams>() == 32);

/// Per-sample scratch of the fit. Mirrors `struct FitScratch`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct FitScratch {
    /// `ln Kbar_6`.
    pub lnk6: f64,
    /// `ln Kbar_8`.
    pub lnk8: f64,
    /// `(d ln K / dt)^-1`.
    pub y: f64,
    /// 1 where `y` is valid.
    pub y_ok: u32,
    /// Bits 0, 1: `lnk6`, `lnk8` valid.
    pub lnk_ok: u32,
}
const _: () = assert!(std::mem::size_of::<FitScratch>() == 32);

/// What the device's fit measured. Mirrors `struct SnapFit`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct SnapFit {
    /// `t*` from `Kbar_6` (with [`FIT_P6`]).
    pub t_star6: f64,
    /// `alpha` from `Kbar_6`.
    pub alpha6: f64,
    /// `t*` from `Kbar_8` (with [`FIT_P8`]).
    pub t_star8: f64,
    /// `alpha` from `Kbar_8`.
    pub alpha8: f64,
    /// Window start (with [`FIT_WINDOW`]).
    pub window0: f64,
    /// Window end.
    pub window1: f64,
    /// `Kbar_6` at the window's start.
    pub kbar0: f64,
    /// `Kbar_6` at its end.
    pub kbar1: f64,
    /// Time of the peak (with [`FIT_KPEAK`]).
    pub t_kpeak: f64,
    /// `Kbar_6` there.
    pub kbar_peak: f64,
    /// Reversal time (with [`FIT_REVERSAL`]).
    pub t_reversal: f64,
    /// `beta` (with [`FIT_BETA`]).
    pub beta: f64,
    /// Largest turning angle of the last sample.
    pub last_theta: f64,
    /// Which values were measured.
    pub flags: u32,
    /// Local exponents in `local`.
    pub n_local: u32,
    /// Bits: local exponents 0..32 that are finite.
    pub local_ok_lo: u32,
    /// Bits: local exponents 32..64 that are finite.
    pub local_ok_hi: u32,
    /// [`FIT_DONE`], or [`FIT_LEFT_TO_HOST`].
    pub status: u32,
    /// Padding.
    pub _pad: u32,
    /// The first pass's `t*` of the `p = 6` fit ([`BlowUpFit::t_star_first`]).
    pub t_first6: f64,
    /// That of the `p = 8` fit.
    pub t_first8: f64,
    /// `[t* - t, -d ln Kbar_6 / d ln(t* - t)]`.
    pub local: [[f64; 2]; MAX_ALPHA_LOCAL],
}
const _: () = assert!(std::mem::size_of::<SnapFit>() == 1168);

/// [`SnapFit::flags`]: the window was found.
pub const FIT_WINDOW: u32 = 1;
/// The `p = 6` fit.
pub const FIT_P6: u32 = 2;
/// The `p = 8` fit.
pub const FIT_P8: u32 = 4;
/// The peak.
pub const FIT_KPEAK: u32 = 8;
/// The reversal.
pub const FIT_REVERSAL: u32 = 16;
/// `beta`.
pub const FIT_BETA: u32 = 32;
/// [`SnapFit::status`]: fitted.
pub const FIT_DONE: u32 = 1;
/// Left to the host (the software adapter's loop limit, or too many local exponents).
pub const FIT_LEFT_TO_HOST: u32 = 2;

impl SnapFit {
    /// The report, as [`crate::events::snap::SnapDetector::finish`] makes it; `None` where the
    /// fit was left to the host.
    pub fn report(&self) -> Option<SnapReport> {
        if self.status != FIT_DONE {
            return None;
        }
        let has = |f: u32| self.flags & f != 0;
        let fit = |f: u32, t_star: f64, alpha: f64, t_star_first: f64| {
            has(f).then_some(BlowUpFit {
                t_star,
                alpha,
                t_star_first,
            })
        };
        Some(SnapReport {
            fit_p6: fit(FIT_P6, self.t_star6, self.alpha6, self.t_first6),
            fit_p8: fit(FIT_P8, self.t_star8, self.alpha8, self.t_first8),
            window: has(FIT_WINDOW).then_some([self.window0, self.window1]),
            window_kbar: has(FIT_WINDOW).then_some([self.kbar0, self.kbar1]),
            t_kpeak: has(FIT_KPEAK).then_some(self.t_kpeak),
            kbar_peak: has(FIT_KPEAK).then_some(self.kbar_peak),
            t_reversal: has(FIT_REVERSAL).then_some(self.t_reversal),
            alpha_local: (0..self.n_local as usize)
                .map(|k| {
                    let bits = if k < 32 {
                        self.local_ok_lo >> k
                    } else {
                        self.local_ok_hi >> (k - 32)
                    };
                    let [tau, a] = self.local[k];
                    [tau, if bits & 1 != 0 { a } else { f64::NAN }]
                })
                .collect(),
            beta: has(FIT_BETA).then_some(self.beta),
        })
    }
}

impl GpuContext {
    /// Fits the histories that `runs` place in `hist` (one workgroup each).
    pub(crate) fn snap_fits(
        &self,
        hist: &wgpu::Buffer,
        runs: &[FitParams],
    ) -> Result<Vec<SnapFit>, GpuError> {
        if runs.is_empty() {
            return Ok(Vec::new());
        }
        let n_scratch = runs
            .iter()
            .map(|p| (p.scratch_offset + p.n) as usize)
            .max()
            .unwrap_or(0)
            .max(1);
        let params = self.storage_buffer("fit params", bytemuck::cast_slice(runs));
        let scratch = self.storage_buffer(
            "fit scratch",
            bytemuck::cast_slice(&vec![FitScratch::zeroed(); n_scratch]),
        );
        let fits = self.storage_buffer(
            "snap fits",
            bytemuck::cast_slice(&vec![SnapFit::zeroed(); runs.len()]),
        );
        let rb = self.readback_buffer("snap fits readback", fits.size());
        let bind = self.bind_group(
            "snap fit bindings",
            &self.snap_fit,
            &[&params, hist, &scratch, &fits],
        );
        let mut enc = self.one_pass("snap fit", &self.snap_fit, &bind, runs.len());
        enc.copy_buffer_to_buffer(&fits, 0, &rb, 0, fits.size());
        self.queue.submit([enc.finish()]);
        self.read(&rb)
    }
}
