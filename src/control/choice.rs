//! Which avoiding controller flies: one of the paper's three (§5.2's controllers 1–3) or
//! fieldpilot's method, and the parameters each takes on top of a base. Every command's
//! `--controller` and every table names its controllers with this one type.

use super::apf::{ApfParams, ApfVariant};
use super::avoidance::AvoidParams;

/// The paper's controller number of a variant.
pub fn variant_number(v: ApfVariant) -> usize {
    match v {
        ApfVariant::Full => 1,
        ApfVariant::NoRadialCancellation => 2,
        ApfVariant::NoVelocity => 3,
    }
}

/// An avoiding controller: one of the paper's three, or fieldpilot's method (what every
/// command's `--controller` names, and the controllers of the tables).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Avoider {
    /// The paper's controller 1, 2 or 3.
    Paper(ApfVariant),
    /// fieldpilot's method (controller 1 with [`crate::control::shaping`]'s shaping): the
    /// base's settings of it, or its defaults.
    Fieldpilot,
}

impl Avoider {
    /// `1`, `2`, `3` or `fieldpilot`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "fieldpilot" | "fp" => Some(Self::Fieldpilot),
            k => k.parse::<usize>().ok().and_then(variant_of).map(Self::Paper),
        }
    }

    /// Its cell label (in the CSV and JSON lines): `c1`…`c3` for the paper's, `fieldpilot`.
    pub fn label(self) -> String {
        match self {
            Self::Paper(v) => format!("c{}", variant_number(v)),
            Self::Fieldpilot => "fieldpilot".to_string(),
        }
    }

    /// Its avoidance's parameters on top of `base` (λ, d, d_c, v̄, ṽ and the switches; the
    /// shaping only for fieldpilot's method).
    pub fn params(self, base: &AvoidParams) -> AvoidParams {
        match self {
            Self::Paper(v) => AvoidParams::paper(ApfParams { variant: v, ..base.apf }),
            Self::Fieldpilot => AvoidParams {
                apf: ApfParams { variant: ApfVariant::Full, ..base.apf },
                shaping: Some(base.shaping.unwrap_or_default()),
                plan: base.plan,
            },
        }
    }
}

/// Variant of the paper's controller number.
pub fn variant_of(k: usize) -> Option<ApfVariant> {
    match k {
        1 => Some(ApfVariant::Full),
        2 => Some(ApfVariant::NoRadialCancellation),
        3 => Some(ApfVariant::NoVelocity),
        _ => None,
    }
}
