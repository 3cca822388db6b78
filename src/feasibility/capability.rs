//! The propulsion capability of a spacecraft, read from TOML, and the achievable set it
//! gives at one sample.
//!
//! ```toml
//! max_thrust_n = 0.5        # engine thrust, N (0: no engine)
//! mass_kg = 500.0           # initial (wet) mass, kg
//! isp_s = 3000.0            # specific impulse, s
//! dv_budget_km_s = 1.2      # optional: total engine delta-V, km/s
//! [sail]                    # optional: a flat solar sail
//! area_m2 = 1200.0
//! reflectivity = 0.9        # specular fraction, 0..1
//! cone_deg = 60.0           # largest angle between the force and the Sun line, (0, 90]
//! [tether]                  # optional: an electrodynamic tether
//! length_m = 3000.0
//! current_a = 1.0
//! [per_axis]                # optional: engine limits per axis of a local frame
//! frame = "rtn"             # "rtn" or "vnc"
//! max_n = [0.1, 0.5, 0.2]   # |F_r|, |F_t|, |F_n| (or |F_v|, |F_n|, |F_c|), N
//! ```
//!
//! The systems present act together: the achievable acceleration is the (Minkowski) sum of
//! the engine's set, the sail's and the tether's. Only the engine spends propellant.

use std::path::Path;

use hifitime::Epoch;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::dynamics::local::LocalFrame;
use crate::dynamics::nongrav::{Shadow, sunlit_fraction};
use crate::dynamics::{AU_KM, G0, SOLAR_PRESSURE_1AU};
use crate::input::{InputError, TomlSource};

/// A flat solar sail.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sail {
    pub area_m2: f64,
    /// Specular reflectivity, 0 (black) to 1 (perfect mirror).
    pub reflectivity: f64,
    /// Half-angle of the pointing cone about the Sun line, degrees, in (0, 90].
    pub cone_deg: f64,
}

/// An electrodynamic tether.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tether {
    pub length_m: f64,
    pub current_a: f64,
}

/// The local frame of per-axis limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AxisFrame {
    Rtn,
    Vnc,
}

/// Engine thrust limits per axis of a local frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerAxis {
    pub frame: AxisFrame,
    /// Largest |thrust| along each axis, N.
    pub max_n: [f64; 3],
}

/// The propulsion capability (the capability TOML file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Capability {
    /// Engine thrust, N; 0 for a spacecraft without an engine.
    pub max_thrust_n: f64,
    /// Initial (wet) mass, kg.
    pub mass_kg: f64,
    /// Engine specific impulse, s.
    pub isp_s: f64,
    /// Total engine delta-V available, km/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dv_budget_km_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sail: Option<Sail>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tether: Option<Tether>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_axis: Option<PerAxis>,
}

use crate::dynamics::magnetic::dipole_field;

/// The achievable set at one sample, km/s^2, for a given mass.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Engine: |u_e| <= radius.
    pub engine: Option<EngineLimits>,
    pub sail: Option<SailLimits>,
    pub tether: Option<TetherLimits>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct EngineLimits {
    pub radius: f64,
    /// Local axes as columns and the limit along each, km/s^2.
    pub axes: Option<(Matrix3<f64>, [f64; 3])>,
}

/// The inner convex approximation of a flat sail's set: within `cos_cone` of the unit
/// anti-Sun direction `away` (never sunward) and no larger than the flat sail's acceleration
/// at the cone's edge, `radius` (zero in umbra).
#[derive(Debug, Clone, PartialEq)]
pub struct SailLimits {
    pub away: Vector3<f64>,
    pub cos_cone: f64,
    pub radius: f64,
}

/// A tether's set: perpendicular to the unit field direction, no larger than I L |B| / m.
#[derive(Debug, Clone, PartialEq)]
pub struct TetherLimits {
    pub field: Vector3<f64>,
    pub radius: f64,
}

impl Capability {
    /// Reads and validates a capability file.
    pub fn from_file(path: &Path) -> Result<Capability, InputError> {
        let text = InputError::read_text(path, "a readable capability TOML file")?;
        Self::parse(path, &text)
    }

    /// Parses and validates capability text (`path` for messages).
    pub fn parse(path: &Path, text: &str) -> Result<Capability, InputError> {
        let src = TomlSource {
            path,
            text,
            what: "capability",
        };
        let cap: Capability = src.parse()?;
        cap.validate(&src)?;
        Ok(cap)
    }

    /// Checks every value against its valid range.
    pub fn validate(&self, src: &TomlSource<'_>) -> Result<(), InputError> {
        let check = |ok: bool, key: &str, v: f64, expected: &str| {
            if ok && v.is_finite() {
                Ok(())
            } else {
                Err(src.error_at_key(key, &v.to_string(), format!("{key} {expected}")))
            }
        };
        check(
            self.max_thrust_n >= 0.0,
            "max_thrust_n",
            self.max_thrust_n,
            ">= 0",
        )?;
        check(self.mass_kg > 0.0, "mass_kg", self.mass_kg, "> 0")?;
        check(self.isp_s > 0.0, "isp_s", self.isp_s, "> 0")?;
        if let Some(b) = self.dv_budget_km_s {
            check(b >= 0.0, "dv_budget_km_s", b, ">= 0")?;
        }
        if let Some(s) = &self.sail {
            check(s.area_m2 > 0.0, "area_m2", s.area_m2, "> 0")?;
            check(
                (0.0..=1.0).contains(&s.reflectivity),
                "reflectivity",
                s.reflectivity,
                "in [0, 1]",
            )?;
            check(
                s.cone_deg > 0.0 && s.cone_deg <= 90.0,
                "cone_deg",
                s.cone_deg,
                "in (0, 90]",
            )?;
        }
        if let Some(t) = &self.tether {
            check(t.length_m > 0.0, "length_m", t.length_m, "> 0")?;
            check(t.current_a > 0.0, "current_a", t.current_a, "> 0")?;
        }
        if let Some(p) = &self.per_axis {
            for v in p.max_n {
                check(v >= 0.0, "max_n", v, "entries >= 0")?;
            }
        }
        let has_any = self.max_thrust_n > 0.0 || self.sail.is_some() || self.tether.is_some();
        if !has_any {
            return Err(src.error_at_key(
                "max_thrust_n",
                "0",
                "max_thrust_n > 0, or a [sail] or [tether] table: the spacecraft needs some propulsion",
            ));
        }
        Ok(())
    }

    /// True when the only system is the engine.
    pub fn engine_only(&self) -> bool {
        self.max_thrust_n > 0.0 && self.sail.is_none() && self.tether.is_none()
    }

    /// Effective exhaust velocity g0 Isp, km/s.
    pub fn exhaust_km_s(&self) -> f64 {
        G0 * self.isp_s / 1000.0
    }

    /// The achievable set at a state (Earth-centred inertial r, v at `epoch`) for mass
    /// `mass_kg`. Sail and tether need the Earth-centred inertial state; the engine needs
    /// r and v only for per-axis limits.
    pub fn limits(&self, epoch: Epoch, r: &Vector3<f64>, v: &Vector3<f64>, mass_kg: f64) -> Limits {
        let engine = (self.max_thrust_n > 0.0).then(|| EngineLimits {
            radius: self.max_thrust_n / mass_kg / 1000.0,
            axes: self.per_axis.and_then(|p| {
                let frame = match p.frame {
                    AxisFrame::Rtn => LocalFrame::Rtn,
                    AxisFrame::Vnc => LocalFrame::Vnc,
                };
                frame
                    .axes(r, v)
                    .map(|m| (m, p.max_n.map(|f| f / mass_kg / 1000.0)))
            }),
        });
        let sail = self.sail.map(|s| {
            let sun = crate::dynamics::bodies::sun_position(epoch);
            let d = r - sun;
            let dist = d.norm();
            let (lit, _) = sunlit_fraction(Shadow::Conical, r, &sun);
            let cos = s.cone_deg.to_radians().cos();
            // Normal force of a flat sail at angle theta: (1 + rho) P A cos^2(theta); at the
            // cone's edge it is the smallest over the cone (an inner bound).
            let force = (1.0 + s.reflectivity)
                * SOLAR_PRESSURE_1AU
                * (AU_KM / dist).powi(2)
                * s.area_m2
                * cos
                * cos
                * lit;
            SailLimits {
                away: d / dist,
                cos_cone: cos,
                radius: force / mass_kg / 1000.0,
            }
        });
        let tether = self.tether.map(|t| {
            let b = dipole_field(epoch, r);
            TetherLimits {
                field: b.normalize(),
                radius: t.current_a * t.length_m * b.norm() / mass_kg / 1000.0,
            }
        });
        Limits {
            engine,
            sail,
            tether,
        }
    }
}
