//! Rigid body, cable, unbalance, cogging, LuGre friction and the voltage-mode motor: one
//! 0.1 ms substep of the reference integration scheme.

use super::base::BaseKinematics;
use super::params::PlantParams;
use super::trig::{shift, shift_sin};

/// Standard gravity, m/s^2.
pub const GRAVITY: f64 = 9.80665;

/// Below this `a dt` the bristle update uses the explicit limit `z + omega_r dt`.
const LUGRE_EXACT_THRESHOLD: f64 = 1e-9;

/// Current scale of the dead-time term `Vdt tanh(i / 0.01)`, A.
const DEAD_TIME_CURRENT: f64 = 0.01;

/// Mechanical and electrical state (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct State {
    /// Platform inertial angle `theta`, rad.
    pub theta: f64,
    /// Platform inertial rate `omega`, rad/s.
    pub omega: f64,
    /// Motor current `i`, A.
    pub current: f64,
    /// LuGre bristle state `z`, rad.
    pub bristle: f64,
}

/// The base at one instant, with the unbalance torque reduced to
/// `tau_unb = cos(theta) * unb_cos + sin(theta) * unb_sin`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BaseSample {
    /// Base angle, rad.
    pub angle: f64,
    /// Base rate, rad/s.
    pub rate: f64,
    sin_angle: f64,
    cos_angle: f64,
    unb_cos: f64,
    unb_sin: f64,
}

/// The platform angle and cogging argument at a substep's start with their sines; carried from
/// substep to substep (shifted by each substep's small increment) and evaluated exactly once
/// per control step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StageAnchor {
    theta: f64,
    sin: f64,
    cos: f64,
    cog_arg: f64,
    cog_sin: f64,
    cog_cos: f64,
}

/// The parameters rearranged for the substep loop.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Model {
    inv_inertia: f64,
    tc: f64,
    tstat_minus_tc: f64,
    inv_ws: f64,
    sig0: f64,
    inv_sig0: f64,
    sig1: f64,
    sig2: f64,
    kc: f64,
    alc: f64,
    cc: f64,
    mrx: f64,
    my: f64,
    pivot_d: f64,
    pivot_h: f64,
    resistance: f64,
    inv_inductance: f64,
    kt: f64,
    volts_per_pwm: f64,
    deadband: f64,
    vdt: f64,
    imax: f64,
    tcog: f64,
    ncog: f64,
    motor_on: bool,
}

impl Model {
    pub fn new(p: &PlantParams) -> Self {
        Self {
            inv_inertia: 1.0 / p.inertia,
            tc: p.coulomb_torque,
            tstat_minus_tc: p.static_torque - p.coulomb_torque,
            inv_ws: 1.0 / p.stribeck_velocity,
            sig0: p.bristle_stiffness,
            inv_sig0: 1.0 / p.bristle_stiffness,
            sig1: p.bristle_damping,
            sig2: p.viscous_friction,
            kc: p.cable_stiffness,
            alc: p.cable_stiffening,
            cc: p.cable_damping,
            mrx: p.mass_offset_horizontal,
            my: -p.mass_offset_below,
            pivot_d: p.pivot_d,
            pivot_h: p.pivot_h,
            resistance: p.resistance,
            inv_inductance: 1.0 / p.inductance,
            kt: p.torque_constant,
            volts_per_pwm: p.bus_voltage / 50.0,
            deadband: p.deadband_pwm,
            vdt: p.dead_time_voltage,
            imax: p.current_limit,
            tcog: p.cogging_torque,
            ncog: p.cogging_periods,
            motor_on: p.motor_on,
        }
    }

    /// Drive level `du` after the deadband for a clamped PWM `u`.
    #[inline]
    pub fn drive(&self, u: f64) -> f64 {
        let du = u - 50.0;
        if du.abs() <= self.deadband {
            0.0
        } else {
            du - du.signum() * self.deadband
        }
    }

    /// Precomputes the base-dependent parts of the unbalance torque.
    #[inline]
    pub fn base_sample(&self, k: &BaseKinematics) -> BaseSample {
        let (sb, cb) = if k.angle == 0.0 {
            (0.0, 1.0)
        } else {
            k.angle.sin_cos()
        };
        self.base_sample_with(k, sb, cb)
    }

    /// Like [`Model::base_sample`], shifting the base angle's sine and cosine from `previous`.
    #[inline]
    pub fn base_sample_after(&self, k: &BaseKinematics, previous: &BaseSample) -> BaseSample {
        let (sb, cb) = if k.angle == 0.0 {
            (0.0, 1.0)
        } else {
            shift(
                previous.sin_angle,
                previous.cos_angle,
                k.angle - previous.angle,
                k.angle,
            )
        };
        self.base_sample_with(k, sb, cb)
    }

    #[inline]
    fn base_sample_with(&self, k: &BaseKinematics, sb: f64, cb: f64) -> BaseSample {
        let w2 = k.rate * k.rate;
        let (d, h) = (self.pivot_d, self.pivot_h);
        let ax = k.acceleration * (-d * sb - h * cb) - w2 * (d * cb - h * sb);
        let ay = k.acceleration * (d * cb - h * sb) - w2 * (d * sb + h * cb);
        let g = GRAVITY + ay;
        // tau_unb = -rcx g + rcy ax with (rcx, rcy) = (mrx c - My s, mrx s + My c).
        BaseSample {
            angle: k.angle,
            rate: k.rate,
            sin_angle: sb,
            cos_angle: cb,
            unb_cos: -self.mrx * g + self.my * ax,
            unb_sin: self.my * g + self.mrx * ax,
        }
    }

    /// `(dtheta, domega, di)` at one RK4 stage; `anchor` holds the sines at the substep's
    /// start, from which this stage's are shifted.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn derivatives(
        &self,
        theta: f64,
        omega: f64,
        current: f64,
        base: &BaseSample,
        tau_fric: f64,
        voltage: f64,
        anchor: &StageAnchor,
    ) -> (f64, f64, f64) {
        let theta_r = theta - base.angle;
        let omega_r = omega - base.rate;
        let cable = -self.kc * theta_r * (1.0 + self.alc * theta_r * theta_r) - self.cc * omega_r;
        let cog_arg = self.ncog * theta_r;
        let cog_sin = shift_sin(
            anchor.cog_sin,
            anchor.cog_cos,
            cog_arg - anchor.cog_arg,
            cog_arg,
        );
        let cog = -self.tcog * cog_sin;
        let (s, c) = shift(anchor.sin, anchor.cos, theta - anchor.theta, theta);
        let unbalance = c * base.unb_cos + s * base.unb_sin;
        let domega = (self.kt * current + cable + unbalance + cog - tau_fric) * self.inv_inertia;
        let di = if self.motor_on {
            (voltage - self.resistance * current - self.kt * omega_r) * self.inv_inductance
        } else {
            0.0
        };
        (omega, domega, di)
    }

    /// The exact anchor for `state` with the base at `base`.
    #[inline]
    pub fn anchor(&self, state: &State, base: &BaseSample) -> StageAnchor {
        let cog_arg = self.ncog * (state.theta - base.angle);
        let (sin, cos) = state.theta.sin_cos();
        let (cog_sin, cog_cos) = cog_arg.sin_cos();
        StageAnchor {
            theta: state.theta,
            sin,
            cos,
            cog_arg,
            cog_sin,
            cog_cos,
        }
    }

    /// Advances `state` by one substep of length `dt` with drive level `du`, given the base at
    /// the substep's start, midpoint and end; `anchor_io` must belong to `state` and `start` and
    /// is moved to the new state and `end`.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub fn substep(
        &self,
        state: &mut State,
        anchor_io: &mut StageAnchor,
        du: f64,
        dt: f64,
        start: &BaseSample,
        mid: &BaseSample,
        end: &BaseSample,
    ) {
        let voltage =
            self.volts_per_pwm * du - self.vdt * (state.current * (1.0 / DEAD_TIME_CURRENT)).tanh();

        // LuGre, frozen relative rate (platform at the start, base at the midpoint), exact z.
        let omega_r = state.omega - mid.rate;
        let x = omega_r * self.inv_ws;
        // exp underflows to exactly 0 below -745.2; skip libm's slow underflow path.
        let stribeck = if x * x < 746.0 { (-(x * x)).exp() } else { 0.0 };
        let gv = self.tc + self.tstat_minus_tc * stribeck;
        let a = self.sig0 * omega_r.abs() / gv;
        let z = state.bristle;
        let z_new = if a * dt > LUGRE_EXACT_THRESHOLD {
            // omega_r / a, without the division.
            let z_ss = gv.copysign(omega_r) * self.inv_sig0;
            z_ss + (z - z_ss) * (-a * dt).exp()
        } else {
            z + omega_r * dt
        };
        let zdot = (z_new - z) / dt;
        let tau_fric =
            self.sig0 * (z + z_new) * 0.5 + self.sig1 * stribeck * zdot + self.sig2 * omega_r;
        state.bristle = z_new;

        // Classic RK4 on (theta, omega, i).
        let (t0, w0, i0) = (state.theta, state.omega, state.current);
        let half = 0.5 * dt;
        let anchor_now = *anchor_io;
        let anchor = &anchor_now;
        let k1 = self.derivatives(t0, w0, i0, start, tau_fric, voltage, anchor);
        let k2 = self.derivatives(
            t0 + half * k1.0,
            w0 + half * k1.1,
            i0 + half * k1.2,
            mid,
            tau_fric,
            voltage,
            anchor,
        );
        let k3 = self.derivatives(
            t0 + half * k2.0,
            w0 + half * k2.1,
            i0 + half * k2.2,
            mid,
            tau_fric,
            voltage,
            anchor,
        );
        let k4 = self.derivatives(
            t0 + dt * k3.0,
            w0 + dt * k3.1,
            i0 + dt * k3.2,
            end,
            tau_fric,
            voltage,
            anchor,
        );
        let sixth = dt / 6.0;
        state.theta = t0 + sixth * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
        state.omega = w0 + sixth * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        state.current = if self.motor_on {
            (i0 + sixth * (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2)).clamp(-self.imax, self.imax)
        } else {
            0.0
        };
        *anchor_io = anchor_next(anchor, state.theta, self.ncog * (state.theta - end.angle));
    }
}

/// The anchor moved to `theta` and `cog_arg`.
#[inline]
fn anchor_next(a: &StageAnchor, theta: f64, cog_arg: f64) -> StageAnchor {
    let (sin, cos) = shift(a.sin, a.cos, theta - a.theta, theta);
    let (cog_sin, cog_cos) = shift(a.cog_sin, a.cog_cos, cog_arg - a.cog_arg, cog_arg);
    StageAnchor {
        theta,
        sin,
        cos,
        cog_arg,
        cog_sin,
        cog_cos,
    }
}
