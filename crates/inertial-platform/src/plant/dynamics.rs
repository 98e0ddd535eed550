//! Rigid body, cable, unbalance, cogging, LuGre friction and the voltage-mode motor: one
//! 0.1 ms substep of the reference integration scheme.

use super::base::BaseKinematics;
use super::params::PlantParams;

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
    unb_cos: f64,
    unb_sin: f64,
}

/// The parameters rearranged for the substep loop.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Model {
    inv_inertia: f64,
    tc: f64,
    tstat_minus_tc: f64,
    inv_ws: f64,
    sig0: f64,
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
        let w2 = k.rate * k.rate;
        let (d, h) = (self.pivot_d, self.pivot_h);
        let ax = k.acceleration * (-d * sb - h * cb) - w2 * (d * cb - h * sb);
        let ay = k.acceleration * (d * cb - h * sb) - w2 * (d * sb + h * cb);
        let g = GRAVITY + ay;
        // tau_unb = -rcx g + rcy ax with (rcx, rcy) = (mrx c - My s, mrx s + My c).
        BaseSample {
            angle: k.angle,
            rate: k.rate,
            unb_cos: -self.mrx * g + self.my * ax,
            unb_sin: self.my * g + self.mrx * ax,
        }
    }

    /// `(dtheta, domega, di)` at one RK4 stage.
    #[inline]
    fn derivatives(
        &self,
        theta: f64,
        omega: f64,
        current: f64,
        base: &BaseSample,
        tau_fric: f64,
        voltage: f64,
    ) -> (f64, f64, f64) {
        let theta_r = theta - base.angle;
        let omega_r = omega - base.rate;
        let cable = -self.kc * theta_r * (1.0 + self.alc * theta_r * theta_r) - self.cc * omega_r;
        let cog = -self.tcog * (self.ncog * theta_r).sin();
        let (s, c) = theta.sin_cos();
        let unbalance = c * base.unb_cos + s * base.unb_sin;
        let domega = (self.kt * current + cable + unbalance + cog - tau_fric) * self.inv_inertia;
        let di = if self.motor_on {
            (voltage - self.resistance * current - self.kt * omega_r) * self.inv_inductance
        } else {
            0.0
        };
        (omega, domega, di)
    }

    /// Advances `state` by one substep of length `dt` with drive level `du`, given the base at
    /// the substep's start, midpoint and end.
    #[inline]
    pub fn substep(
        &self,
        state: &mut State,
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
        let stribeck = (-(x * x)).exp();
        let gv = self.tc + self.tstat_minus_tc * stribeck;
        let a = self.sig0 * omega_r.abs() / gv;
        let z = state.bristle;
        let z_new = if a * dt > LUGRE_EXACT_THRESHOLD {
            let z_ss = omega_r / a;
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
        let k1 = self.derivatives(t0, w0, i0, start, tau_fric, voltage);
        let k2 = self.derivatives(
            t0 + half * k1.0,
            w0 + half * k1.1,
            i0 + half * k1.2,
            mid,
            tau_fric,
            voltage,
        );
        let k3 = self.derivatives(
            t0 + half * k2.0,
            w0 + half * k2.1,
            i0 + half * k2.2,
            mid,
            tau_fric,
            voltage,
        );
        let k4 = self.derivatives(
            t0 + dt * k3.0,
            w0 + dt * k3.1,
            i0 + dt * k3.2,
            end,
            tau_fric,
            voltage,
        );
        let sixth = dt / 6.0;
        state.theta = t0 + sixth * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
        state.omega = w0 + sixth * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        state.current = if self.motor_on {
            (i0 + sixth * (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2)).clamp(-self.imax, self.imax)
        } else {
            0.0
        };
    }
}
