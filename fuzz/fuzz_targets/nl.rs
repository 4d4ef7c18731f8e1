//! `.nl` reader (text and binary): any bytes give a model or an error; a model that
//! reads evaluates its outputs and gradients at the initial point without panicking.
#![no_main]
use libfuzzer_sys::fuzz_target;
use postura_nl::{parse_nl, Evaluator, Output};

fuzz_target!(|data: &[u8]| {
    let Ok(model) = parse_nl(data) else {
        return;
    };
    let n = model.header.n_vars;
    let x: Vec<f64> = (0..n).map(|i| model.x0.get(i).copied().unwrap_or(0.0)).collect();
    let mut e = Evaluator::new(&model);
    e.forward(&x);
    for k in 0..model.header.n_objs {
        let _ = e.value(Output::Objective(k));
        e.gradient(Output::Objective(k), |_, _| {});
    }
    for k in 0..model.header.n_cons {
        let _ = e.value(Output::Constraint(k));
        e.gradient(Output::Constraint(k), |_, _| {});
    }
});
