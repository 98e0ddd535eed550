//! A literal, slow transcription of the reference model (every sine evaluated directly, the
//! formulas in the order of the design notes) against the optimised simulator, at conditions
//! and parameters the golden files do not cover.

use inertial_platform::plant::gyro::{ButterworthCoefficients, quantise};
use inertial_platform::plant::{
    GRAVITY, GyroReadings, NoiseSettings, Plant, PlantParams, Simulator, VibrationCondition,
};
use std::f64::consts::{PI, TAU};

struct Literal {
    p: PlantParams,
    amplitude: f64,
    w: f64,
    phase: f64,
    theta: f64,
    omega: f64,
    i: f64,
    z: f64,
    u_prev: f64,
    k: usize,
    filters: [([f64; 2], [f64; 2]); 2],
    c: ButterworthCoefficients,
}

impl Literal {
    fn new(p: PlantParams, amplitude_deg: f64, frequency_hz: f64, phase: f64) -> Self {
        Self {
            p,
            amplitude: amplitude_deg * PI / 180.0,
            w: TAU * frequency_hz,
            phase,
            theta: 0.0,
            omega: 0.0,
            i: 0.0,
            z: 0.0,
            u_prev: 50.0,
            k: 0,
            filters: [([0.0; 2], [0.0; 2]); 2],
            c: ButterworthCoefficients::low_pass(p.gyro.cutoff_hz, 1000.0),
        }
    }

    /// (theta_b, omega_b, alpha_b) at time t.
    fn base(&self, t: f64) -> (f64, f64, f64) {
        let tau = t - 2.0;
        let (e, de, dde) = if tau <= 0.0 {
            (0.0, 0.0, 0.0)
        } else if tau < 1.0 {
            (
                3.0 * tau * tau - 2.0 * tau.powi(3),
                6.0 * tau - 6.0 * tau * tau,
                6.0 - 12.0 * tau,
            )
        } else {
            (1.0, 0.0, 0.0)
        };
        let s = (self.w * tau + self.phase).sin();
        let c = (self.w * tau + self.phase).cos();
        let a = self.amplitude;
        (
            a * e * s,
            a * (de * s + e * self.w * c),
            a * (dde * s + 2.0 * de * self.w * c - e * self.w * self.w * s),
        )
    }

    fn f(&self, t: f64, x: [f64; 3], tau_fric: f64, v: f64) -> [f64; 3] {
        let p = &self.p;
        let (tb, wb, ab) = self.base(t);
        let [theta, omega, i] = x;
        let (tr, wr) = (theta - tb, omega - wb);
        let cable =
            -p.cable_stiffness * tr * (1.0 + p.cable_stiffening * tr * tr) - p.cable_damping * wr;
        let cog = -p.cogging_torque * (p.cogging_periods * tr).sin();
        let my = -p.mass_offset_below;
        let rcx = p.mass_offset_horizontal * theta.cos() - my * theta.sin();
        let rcy = p.mass_offset_horizontal * theta.sin() + my * theta.cos();
        let (d, h) = (p.pivot_d, p.pivot_h);
        let ax = ab * (-d * tb.sin() - h * tb.cos()) - wb * wb * (d * tb.cos() - h * tb.sin());
        let ay = ab * (d * tb.cos() - h * tb.sin()) - wb * wb * (d * tb.sin() + h * tb.cos());
        let unb = -rcx * (GRAVITY + ay) + rcy * ax;
        let domega = (p.torque_constant * i + cable + unb + cog - tau_fric) / p.inertia;
        let di = if p.motor_on {
            (v - p.resistance * i - p.torque_constant * wr) / p.inductance
        } else {
            0.0
        };
        [omega, domega, di]
    }

    fn step(&mut self, u: f64) -> (GyroReadings, f64) {
        let p = self.p;
        let u = u.clamp(40.0, 60.0);
        let dt = 1e-4;
        let t_k = 0.02 * self.k as f64;
        let latency = (p.command_latency_s / dt).round() as usize;
        for j in 0..200 {
            let t = t_k + j as f64 * dt;
            let uj = if j < latency { self.u_prev } else { u };
            let mut du = uj - 50.0;
            du = if du.abs() <= p.deadband_pwm {
                0.0
            } else {
                du - du.signum() * p.deadband_pwm
            };
            let v = p.bus_voltage * du / 50.0 - p.dead_time_voltage * (self.i / 0.01).tanh();
            let wr = self.omega - self.base(t + dt / 2.0).1;
            let st = (-(wr / p.stribeck_velocity).powi(2)).exp();
            let gv = p.coulomb_torque + (p.static_torque - p.coulomb_torque) * st;
            let a = p.bristle_stiffness * wr.abs() / gv;
            let z_new = if a * dt > 1e-9 {
                let zss = wr / a;
                zss + (self.z - zss) * (-a * dt).exp()
            } else {
                self.z + wr * dt
            };
            let zdot = (z_new - self.z) / dt;
            let tau_f = p.bristle_stiffness * (self.z + z_new) / 2.0
                + p.bristle_damping * st * zdot
                + p.viscous_friction * wr;
            self.z = z_new;
            let x = [self.theta, self.omega, self.i];
            let add = |x: [f64; 3], k: [f64; 3], h: f64| {
                [x[0] + h * k[0], x[1] + h * k[1], x[2] + h * k[2]]
            };
            let k1 = self.f(t, x, tau_f, v);
            let k2 = self.f(t + dt / 2.0, add(x, k1, dt / 2.0), tau_f, v);
            let k3 = self.f(t + dt / 2.0, add(x, k2, dt / 2.0), tau_f, v);
            let k4 = self.f(t + dt, add(x, k3, dt), tau_f, v);
            let n: Vec<f64> = (0..3)
                .map(|m| x[m] + dt / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m]))
                .collect();
            self.theta = n[0];
            self.omega = n[1];
            self.i = if p.motor_on {
                n[2].clamp(-p.current_limit, p.current_limit)
            } else {
                0.0
            };
            if j % 10 == 9 {
                let rates = [self.omega * 180.0 / PI, self.base(t + dt).1 * 180.0 / PI];
                for (filter, r) in self.filters.iter_mut().zip(rates) {
                    let c = &self.c;
                    let y = c.numerator[0] * r
                        + c.numerator[1] * filter.0[0]
                        + c.numerator[2] * filter.0[1]
                        - c.denominator[0] * filter.1[0]
                        - c.denominator[1] * filter.1[1];
                    filter.0 = [r, filter.0[0]];
                    filter.1 = [y, filter.1[0]];
                }
            }
        }
        self.u_prev = u;
        self.k += 1;
        let y_p = quantise(self.filters[0].1[0], &p.gyro);
        let y_base = quantise(self.filters[1].1[0], &p.gyro);
        (
            GyroReadings {
                y_p,
                y_b: y_base - y_p,
            },
            self.theta * 180.0 / PI,
        )
    }
}

fn compare(
    params: PlantParams,
    amplitude: f64,
    frequency: f64,
    phase: f64,
    pwm: impl Fn(usize) -> f64,
) {
    let condition = VibrationCondition::new(amplitude, frequency).with_phase(phase);
    let mut fast = Simulator::new(params, condition, NoiseSettings::OFF, 0).unwrap();
    let mut slow = Literal::new(params, amplitude, frequency, phase);
    let mut worst = 0.0_f64;
    for k in 0..500 {
        let u = pwm(k);
        let (r_slow, theta_slow) = slow.step(u);
        let r_fast = fast.step(u).unwrap();
        let theta_fast = fast.truth().unwrap().theta_deg;
        worst = worst.max((theta_fast - theta_slow).abs());
        assert!(
            (theta_fast - theta_slow).abs() < 1e-8,
            "k={k}: {theta_fast} vs {theta_slow}"
        );
        let q = params.gyro.quantum * 1.000001;
        assert!((r_fast.y_p - r_slow.y_p).abs() <= q, "k={k}");
        assert!((r_fast.y_b - r_slow.y_b).abs() <= q, "k={k}");
    }
    eprintln!("A={amplitude} f={frequency}: max |theta fast - literal| = {worst:.2e} deg");
}

#[test]
fn fast_simulator_matches_the_literal_model_at_large_amplitude_and_saturated_drive() {
    // A square wave between the PWM limits: large currents, rates and cogging shifts.
    compare(PlantParams::default(), 10.0, 6.4, 2.0, |k| {
        if (k / 15) % 2 == 0 { 60.0 } else { 40.0 }
    });
}

#[test]
fn fast_simulator_matches_the_literal_model_with_off_axis_pivot_and_other_parameters() {
    let params = PlantParams {
        pivot_d: 0.05,
        pivot_h: -0.03,
        mass_offset_horizontal: 2e-3,
        cogging_torque: 5e-3,
        cogging_periods: 12.0,
        command_latency_s: 7.3e-3,
        deadband_pwm: 1.5,
        ..PlantParams::default()
    };
    compare(params, 4.0, 2.4, 5.5, |k| {
        50.0 + 6.0 * (0.05 * k as f64).sin()
    });
}
