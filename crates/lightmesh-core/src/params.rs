use std::fmt;
use std::str::FromStr;
use std::sync::Arc;

use templates_gen::{ParamError, Params as TemplateParams, Template};

/// Largest accepted kI. A sphere of radius kI * h holds about 4 kI^3 light
/// points, so beyond this one shaded point would cost tens of thousands of
/// lookups; the paper works with 1.1 to 3.
pub const MAX_KI: f32 = 16.0;

/// How an interpolation set is cleared of light points that the shaded point
/// cannot see (the paper's "local visibility", Tables 3-4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LocalVisibility {
    /// No filter: light leaks through thin walls and from inside objects.
    None,
    /// The light-mesh function: a light point inside a closed object is
    /// dropped; decided once per light point by crossing parity.
    Ct,
    /// An exact short ray from the shaded point to every light point.
    Ot,
}

impl LocalVisibility {
    pub const ALL: [LocalVisibility; 3] = [
        LocalVisibility::None,
        LocalVisibility::Ct,
        LocalVisibility::Ot,
    ];

    pub fn name(self) -> &'static str {
        match self {
            LocalVisibility::None => "none",
            LocalVisibility::Ct => "ct",
            LocalVisibility::Ot => "ot",
        }
    }
}

impl fmt::Display for LocalVisibility {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for LocalVisibility {
    type Err = LmmError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        LocalVisibility::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| LmmError::UnknownLocalVisibility(s.to_string()))
    }
}

/// Parameters of the Light Meshes Method.
///
/// The template itself (for `templates = true`) is passed to
/// [`crate::LmmVisibility::new`] separately: loading or writing template
/// files is the caller's business, this crate does no file I/O.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmmParams {
    /// Light points along the scene's X extent: h = extent_x / cc.
    pub cc: u32,
    /// Interpolation radius in mesh steps: r = ki * h.
    pub ki: f32,
    pub local_vis: LocalVisibility,
    /// Acceleration T (method.md section 3): snap the shaded point to the
    /// nearest subgrid point and read its interpolation sphere from a
    /// template instead of looping over the cube around the sphere.
    pub templates: bool,
    /// Subgrid divisions per mesh-cell edge (the paper's ns); the snap moves
    /// P by at most sqrt(3)/2 * h / ns. Used with `templates` only.
    pub ns: u32,
    /// Acceleration B (method.md section 4): test the template's boundary
    /// points first and accept the interior untested when all of them are
    /// visible. Takes effect only with `templates` and `local_vis = ot`
    /// (the other modes cast no per-point short rays to save).
    pub boundary_first: bool,
    /// With `boundary_first`: also count the points next to the half-space
    /// cut n . (x - P) >= 0 as boundary (tested first), not only the
    /// template's outer layer. See `docs/templates.md` for the measurement.
    pub boundary_cut: bool,
    /// `ct`: a light point that sees a light whose class is known takes
    /// that light's class, without a parity segment (its clear shadow ray
    /// crosses no surface). Off casts a parity segment for every light
    /// point, as the paper does; classes and images are the same either
    /// way, so the switch exists to measure what it saves.
    pub lit_classes: bool,
    /// With `templates`: count a set from the bit masks of what the
    /// thread already met in the shaded point's cell when they hold every
    /// kept light point (`cell_masks.rs`), instead of reading the points.
    /// The counts are the same integers, so images are the same either
    /// way; the switch exists to measure what it saves.
    pub cell_masks: bool,
}

/// Default subgrid divisions per cell edge (docs/templates.md, "Choosing ns").
pub const DEFAULT_NS: u32 = 16;

impl Default for LmmParams {
    /// The paper's middle setting, CC = 100, kI = 2, with `ct`, and every
    /// acceleration on: templates at ns = 16 and boundary-first (which only
    /// acts under `ot`) with the paper's rule, the template's boundary only
    /// (measured in `docs/templates.md`: the cut layer removes most of
    /// its error but also most of its savings).
    fn default() -> Self {
        LmmParams {
            cc: 100,
            ki: 2.0,
            local_vis: LocalVisibility::Ct,
            templates: true,
            ns: DEFAULT_NS,
            boundary_first: true,
            boundary_cut: false,
            lit_classes: true,
            cell_masks: true,
        }
    }
}

impl LmmParams {
    /// Validated parameters; the accelerations keep their defaults.
    pub fn new(cc: u32, ki: f32, local_vis: LocalVisibility) -> Result<Self, LmmError> {
        let p = LmmParams {
            cc,
            ki,
            local_vis,
            ..LmmParams::default()
        };
        p.validate()?;
        Ok(p)
    }

    /// `cc >= 1`, `0 < ki <= MAX_KI` and, with templates, a (ns, kI) pair
    /// that `templates_gen::Params` accepts.
    pub fn validate(&self) -> Result<(), LmmError> {
        if self.cc == 0 {
            return Err(LmmError::BadCc(self.cc));
        }
        if !(self.ki > 0.0 && self.ki <= MAX_KI) {
            return Err(LmmError::BadKi(self.ki));
        }
        if self.templates {
            self.template_params()?;
        }
        Ok(())
    }

    /// How far the template snap can move a shaded point, for mesh step
    /// `h`: sqrt(3)/2 h / ns with templates, 0 without. A template's
    /// candidates lie up to r plus this from the shaded point.
    pub fn snap_bound(&self, h: f32) -> f32 {
        if self.templates {
            0.5 * 3f32.sqrt() * h / self.ns as f32
        } else {
            0.0
        }
    }

    /// The template parameters (ns, kI) these parameters call for.
    pub fn template_params(&self) -> Result<TemplateParams, LmmError> {
        Ok(TemplateParams::new(self.ns, self.ki)?)
    }

    /// Generates the template in memory when `templates` is on (`None`
    /// otherwise), for callers that do not keep template files.
    pub fn generate_template(&self) -> Result<Option<Arc<Template>>, LmmError> {
        if !self.templates {
            return Ok(None);
        }
        Ok(Some(Arc::new(Template::generate(self.template_params()?))))
    }

    /// Whether boundary-first actually runs: it needs the template's
    /// boundary lists and per-point short rays to save.
    pub fn boundary_first_active(&self) -> bool {
        self.boundary_first && self.templates && self.local_vis == LocalVisibility::Ot
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LmmError {
    #[error("CC must be at least 1 (got {0})")]
    BadCc(u32),
    #[error("kI must be a finite number in (0, {MAX_KI}] (got {0})")]
    BadKi(f32),
    #[error("unknown local visibility mode '{0}' (known: none, ct, ot)")]
    UnknownLocalVisibility(String),
    #[error("the scene bounds are not finite: {min:?} .. {max:?}")]
    NonFiniteBounds { min: [f32; 3], max: [f32; 3] },
    #[error("light {0} has a non-finite position")]
    NonFiniteLight(usize),
    #[error(
        "object span {span} does not start where the one before it ends, or ends before it starts"
    )]
    ObjectSpanOutOfOrder { span: usize },
    #[error("the object spans cover {covered} triangles but the accelerator holds {triangles}")]
    ObjectSpansCover { covered: usize, triangles: usize },
    #[error(
        "mesh step h = {h} is too small for coordinates of magnitude {magnitude}: \
         light points would collapse in f32; lower CC"
    )]
    StepTooSmall { h: f32, magnitude: f32 },
    #[error("a light mesh of {dims:?} points is too large; lower CC")]
    LatticeTooLarge { dims: [u64; 3] },
    #[error("bad template parameters: {0}")]
    TemplateParams(#[from] ParamError),
    #[error("templates are on but no template was given (ns = {ns}, kI = {ki})")]
    TemplateMissing { ns: u32, ki: f32 },
    #[error("the template is for ns = {got_ns}, kI = {got_ki}, the parameters ask for ns = {ns}, kI = {ki}")]
    TemplateMismatch {
        ns: u32,
        ki: f32,
        got_ns: u32,
        got_ki: f32,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_round_trip_through_their_names() {
        for m in LocalVisibility::ALL {
            assert_eq!(m.name().parse::<LocalVisibility>(), Ok(m));
            assert_eq!(m.to_string(), m.name());
        }
        assert_eq!(
            "CT".parse::<LocalVisibility>(),
            Err(LmmError::UnknownLocalVisibility("CT".into()))
        );
    }

    #[test]
    fn params_reject_zero_cc_and_bad_ki() {
        let ct = LocalVisibility::Ct;
        assert!(LmmParams::new(1, 0.5, ct).is_ok());
        assert!(LmmParams::new(400, MAX_KI, ct).is_ok());
        assert_eq!(LmmParams::new(0, 2.0, ct), Err(LmmError::BadCc(0)));
        for ki in [0.0, -1.0, f32::NAN, f32::INFINITY, MAX_KI * 1.01] {
            assert!(
                matches!(LmmParams::new(100, ki, ct), Err(LmmError::BadKi(_))),
                "ki = {ki}"
            );
        }
    }
}
