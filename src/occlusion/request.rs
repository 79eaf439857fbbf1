//! An occlusion job as a user asks for it ([`JobRequest`]: radius or radii, mask, σ, range σr
//! and levels, mapping,
//! boundary, kernel, device, region, range, level, input, name), checked into a [`Job`] with
//! each refusal naming its field: `seisocc occlusion` builds one from its flags (the field is
//! the flag), the server from a page's JSON body (the field is the key), so that both refuse
//! the same things in the same words.

use serde::{Deserialize, Serialize};

use super::job::{Device, Job};
use super::mapping::Mapping;
use super::mask::{Mask, MaskShape};
use super::occlusion_cached::Accumulator;
use super::params::{Algorithm, BoundaryMode};
use crate::store::names;
use crate::store::region::RegionSpec;

/// The mask's shape as asked for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MaskKind {
    /// The thesis's (2r+1)³ cube (anisotropic with radii).
    #[default]
    Box,
    /// An ellipsoid of the radii.
    Ellipsoid,
    /// The exact sphere of one radius (Correa & Ma).
    Sphere,
    /// Gaussian weights of σ, truncated at the radii.
    Gauss,
}

/// The kernel as asked for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KernelKind {
    /// The fastest exact kernel for the mask.
    #[default]
    Auto,
    /// f64 over every mask voxel: the reference.
    Brute,
    /// The thesis's cached sweep (box masks).
    Cached,
    /// The same as auto.
    Fast,
}

/// What a user asks to compute; every field has the CLI's default.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JobRequest {
    pub radius: Option<usize>,
    pub radii: Option<[usize; 3]>,
    pub mask: MaskKind,
    pub sigma: Option<f64>,
    /// A bilateral range weight's σr, in normalised intensity (edge-preserving occlusion).
    pub range_sigma: Option<f64>,
    /// The bilateral fast kernel's intensity levels (default from σr).
    pub range_levels: Option<usize>,
    /// A mapping spec (`auto` is resolved by the caller, which runs the selection).
    pub mapping: String,
    /// With `auto`: the intensity interval of interest, normalised (default 0..1).
    pub auto_interval: Option<[f64; 2]>,
    pub boundary: BoundaryMode,
    pub algorithm: KernelKind,
    pub device: Device,
    /// `IL0:IL1,XL0:XL1,T0:T1` in survey units.
    pub region: Option<String>,
    pub range: Option<[f64; 2]>,
    pub level: usize,
    pub input: String,
    pub name: String,
    pub overwrite: bool,
    /// Take over a stale lock (the CLI's `--break-lock`; never from a request body).
    #[serde(skip)]
    pub break_lock: bool,
    /// Continue the output volume a killed job with the same parameters left.
    pub resume: bool,
    /// Bytes for tiles in flight and the brick cache.
    pub memory: u64,
}

impl Default for JobRequest {
    fn default() -> Self {
        JobRequest {
            radius: None,
            radii: None,
            mask: MaskKind::Box,
            sigma: None,
            range_sigma: None,
            range_levels: None,
            mapping: "linear".into(),
            auto_interval: None,
            boundary: BoundaryMode::Zero,
            algorithm: KernelKind::Auto,
            device: Device::Cpu,
            region: None,
            range: None,
            level: 0,
            input: names::AMPLITUDE.into(),
            name: names::OCCLUSION.into(),
            overwrite: false,
            break_lock: false,
            resume: false,
            memory: 1 << 30,
        }
    }
}

/// A refusal: the field at fault and why.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct RequestError {
    pub field: &'static str,
    pub message: String,
}

fn refuse(field: &'static str, message: impl Into<String>) -> RequestError {
    RequestError {
        field,
        message: message.into(),
    }
}

impl JobRequest {
    /// The radii asked for (one radius on every axis, or three).
    pub fn radii(&self) -> Result<[usize; 3], RequestError> {
        match (self.radius, self.radii) {
            (_, Some(r)) => Ok(r),
            (Some(r), None) => Ok([r; 3]),
            (None, None) => Err(refuse("radius", "give a radius R or radii RX,RY,RZ")),
        }
    }

    /// [`JobRequest::job`], with `auto` standing for `linear` until the caller's selection
    /// has run: every other field checked before that (slow) selection.
    pub fn job_unless_auto(&self) -> Result<Job, RequestError> {
        if self.mapping != "auto" {
            return self.job();
        }
        JobRequest {
            mapping: "linear".into(),
            ..self.clone()
        }
        .job()
    }

    /// The checked job (the mapping parsed, not resolved against the store: that is the run's).
    pub fn job(&self) -> Result<Job, RequestError> {
        let radii = self.radii()?;
        let shape = match self.mask {
            MaskKind::Box => MaskShape::Box,
            MaskKind::Ellipsoid => MaskShape::Ellipsoid,
            MaskKind::Sphere if radii[0] != radii[1] || radii[1] != radii[2] => {
                return Err(refuse(
                    "mask",
                    "a sphere takes one radius (use the ellipsoid for three radii)",
                ))
            }
            MaskKind::Sphere => MaskShape::Ellipsoid,
            MaskKind::Gauss => {
                let sigma = self
                    .sigma
                    .unwrap_or(radii.iter().copied().max().unwrap_or(0) as f64 / 3.0);
                if !(sigma > 0.0 && sigma.is_finite()) {
                    return Err(refuse(
                        "sigma",
                        "a Gaussian mask needs σ > 0 (or a radius > 0)",
                    ));
                }
                MaskShape::Gauss { sigma }
            }
        };
        if let Some(s) = self.range_sigma {
            if !(s > 0.0 && s.is_finite()) {
                return Err(refuse(
                    "range-sigma",
                    format!("{s}: a range weight needs σr > 0 (normalised intensity, e.g. 0.1)"),
                ));
            }
        }
        let levels = match (self.range_levels, self.range_sigma, self.algorithm) {
            (None, _, _) => None,
            (Some(_), None, _) => {
                return Err(refuse(
                    "range-levels",
                    "levels are for a bilateral mask: give --range-sigma",
                ))
            }
            (Some(_), _, KernelKind::Brute | KernelKind::Cached) => {
                return Err(refuse(
                    "range-levels",
                    "levels are the fast kernel's: drop them or --algorithm",
                ))
            }
            (Some(b), Some(_), _) if !(4..=4096).contains(&b) => {
                return Err(refuse(
                    "range-levels",
                    format!("{b}: give 4 to 4096 levels"),
                ))
            }
            (Some(b), Some(_), _) => Some(b),
        };
        if self.mapping == "auto" {
            return Err(refuse(
                "mapping",
                "'auto' is resolved before the job is built",
            ));
        }
        let mapping: Mapping = self
            .mapping
            .parse()
            .map_err(|e: super::mapping::MappingError| refuse("mapping", e.to_string()))?;
        let region = match &self.region {
            Some(text) if !text.trim().is_empty() => Some(
                text.parse::<RegionSpec>()
                    .map_err(|e| refuse("region", e.to_string()))?,
            ),
            _ => None,
        };
        if let Some([lo, hi]) = self.range {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(refuse(
                    "range",
                    format!("range {lo}:{hi}: need finite LO < HI"),
                ));
            }
        }
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(refuse(
                "name",
                format!(
                    "'{}': a volume name is letters, digits, '_' and '-'",
                    self.name
                ),
            ));
        }
        if self.name == self.input {
            return Err(refuse("name", "the output must differ from the input"));
        }
        let weighted = mapping.distance_sigma().is_some();
        Ok(Job {
            input: self.input.clone(),
            name: self.name.clone(),
            level: self.level,
            region,
            range: self.range.map(|[lo, hi]| (lo, hi)),
            mapping,
            mask: Mask {
                range_sigma: self.range_sigma,
                ..Mask::new(shape, radii)
            },
            boundary: self.boundary,
            algorithm: match self.algorithm {
                _ if levels.is_some() => super::params::fast_bilateral(
                    &Mask::new(shape, radii),
                    weighted,
                    levels.unwrap_or_default(),
                ),
                KernelKind::Auto | KernelKind::Fast => Algorithm::Auto,
                KernelKind::Brute => Algorithm::Brute,
                KernelKind::Cached => Algorithm::Cached(Accumulator::Integer),
            },
            memory: self.memory,
            codec: bricks::BrickCodec::default(),
            overwrite: self.overwrite,
            break_lock: self.break_lock,
            resume: self.resume,
            device: self.device,
            vram: None,
        })
    }
}
