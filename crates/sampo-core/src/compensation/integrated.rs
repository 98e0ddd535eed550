//! [`CorrectableOutput`] for [`IntegratedNarx`]: a correction of the predicted output also
//! corrects the integral carried by the state, so that the rest of a rollout (and a cost on the
//! integral) sees a consistent state.

use crate::compensation::wrapper::CorrectableOutput;
use crate::learned::{IntegratedNarx, IntegratedState, Regressor};

/// The output is the predicted `y(k+1)`; a correction `delta` of it moves the integral
/// `I(k+1) = I(k) + dt * y(k+1)` by `dt * delta`.
impl<R: Regressor> CorrectableOutput for IntegratedNarx<R> {
    #[inline]
    fn output(&self, state: &IntegratedState) -> f64 {
        state.output()
    }

    #[inline]
    fn correct_output(&self, state: &mut IntegratedState, delta: f64) {
        state.narx.add_to_output(delta);
        state.integral += self.spec().dt * delta;
    }
}

#[cfg(test)]
mod tests {
    use crate::compensation::{Bias, Compensated, CorrectableOutput, InputAffine};
    use crate::learned::{
        DerivedFeature, FeatureSpec, IntegratedNarx, IntegratedSpec, LinearModel, Operand, Signal,
        Target,
    };
    use crate::{Dynamics, Forecast};

    /// `v(k+1) = 0.5 v(k) + 0.1 u(k)`, its integral with dt = 0.02.
    fn model() -> IntegratedNarx<LinearModel> {
        let spec = IntegratedSpec {
            narx: FeatureSpec {
                output: Signal::lags("v", 1),
                inputs: vec![Signal::lags("u", 1)],
                exogenous: vec![],
                target: Target::Absolute,
            },
            derived: vec![DerivedFeature::new("x", Operand::Integral, None)],
            dt: 0.02,
        };
        let linear = LinearModel::new(vec![0.5, 0.1, 0.0], 0.0, vec![], vec![]).unwrap();
        IntegratedNarx::new(spec, linear).unwrap()
    }

    #[test]
    fn a_correction_moves_the_output_and_the_integral_consistently() {
        let m = model();
        let mut state = m.constant_state(1.0, &[0.0], &[], 3.0).unwrap();
        m.step(&mut state, &[2.0], 0, &Forecast::none());
        let (v, i) = (state.output(), state.integral);
        assert!((v - 0.7).abs() < 1e-12 && (i - (3.0 + 0.02 * 0.7)).abs() < 1e-12);
        m.correct_output(&mut state, 0.25);
        assert!((m.output(&state) - 0.95).abs() < 1e-12);
        assert!((state.integral - (3.0 + 0.02 * 0.95)).abs() < 1e-12);
        // The next step sees the corrected output.
        m.step(&mut state, &[0.0], 1, &Forecast::none());
        assert!((state.output() - 0.475).abs() < 1e-12);
    }

    #[test]
    fn the_adaptive_correction_learns_a_rate_offset_and_corrects_the_integral() {
        let m = model();
        let mut c = Compensated::new(m, 0)
            .unwrap()
            .with_adaptive(Default::default(), Bias)
            .unwrap();
        // The plant: the model plus 0.3 on every rate.
        for t in 0..400 {
            let u = f64::from(t % 5);
            let before = c.inner().constant_state(1.0, &[0.0], &[], 0.0).unwrap();
            let measured = 0.5 + 0.1 * u + 0.3;
            c.observe(&before, &[u], &Forecast::none(), measured)
                .unwrap();
        }
        let mut s = c.inner().constant_state(1.0, &[0.0], &[], 0.0).unwrap();
        c.step(&mut s, &[1.0], 0, &Forecast::none());
        assert!((s.output() - 0.9).abs() < 1e-3, "{}", s.output());
        assert!((s.integral - 0.02 * s.output()).abs() < 1e-12);
        // The default features type still builds on this model.
        let _ = Compensated::new(model(), 0)
            .unwrap()
            .with_adaptive(Default::default(), InputAffine::default())
            .unwrap();
    }
}
