//! `[solver]` and `[[solver.fallback]]`: SQP settings over the posture generator's
//! defaults, and the retries tried when a solve fails.

use super::toml_types::SolverToml;
use super::{Ctx, ScenarioError};
use crate::settings::PostureSettings;
use postura_sqp::{HessianMode, HessianUpdate, SqpSettings};
use toml::Spanned;

/// The posture settings of `[solver]`: its overrides of
/// [`PostureSettings::solver_defaults`], and its fallbacks (absent: the one retry of
/// [`PostureSettings::wide_trust_region_retry`]; each fallback starts from `[solver]`).
pub(super) fn posture_settings(
    ctx: &Ctx<'_>,
    solver: &SolverToml,
) -> Result<PostureSettings, ScenarioError> {
    let settings = solver_settings(ctx, solver, PostureSettings::solver_defaults(), "solver")?;
    let fallbacks = match &solver.fallback {
        None => vec![PostureSettings::wide_trust_region_retry(&settings)],
        Some(list) => {
            let mut out = Vec::with_capacity(list.len());
            for (k, f) in list.iter().enumerate() {
                let name = format!("solver.fallback[{k}]");
                if f.fallback.is_some() {
                    return ctx.err(
                        0,
                        format!("{name}.fallback"),
                        "a fallback cannot have fallbacks",
                    );
                }
                out.push(solver_settings(ctx, f, settings.clone(), &name)?);
            }
            out
        }
    };
    Ok(PostureSettings {
        solver: settings,
        fallbacks,
        ..PostureSettings::default()
    })
}

/// `base` with the overrides of `s` (`section` names it in errors: `solver`,
/// `solver.fallback[k]`).
fn solver_settings(
    ctx: &Ctx<'_>,
    s: &SolverToml,
    base: SqpSettings,
    section: &str,
) -> Result<SqpSettings, ScenarioError> {
    let mut out = base;
    if let Some(v) = s.max_iterations {
        out.max_iterations = v;
    }
    if let Some(v) = s.max_restoration_iterations {
        out.max_restoration_iterations = v;
    }
    if let Some(v) = s.restoration_stall_window {
        out.restoration_stall_window = v;
    }
    if let Some(v) = s.restoration_saddle_probes {
        out.restoration_saddle_probes = v;
    }
    positive_overrides(ctx, s, &mut out, section)?;
    if let Some(b) = s.soc_in_main_phase {
        out.soc_in_main_phase = b;
    }
    if let Some(b) = s.resume_restoration {
        out.resume_restoration = b;
    }
    if let Some(b) = s.cautious_growth {
        out.cautious_growth = b;
    }
    if let Some(b) = s.regularize_bfgs {
        out.regularize_bfgs = b;
    }
    if let Some(v) = s.regularize_bfgs_max_size {
        out.regularize_bfgs_max_size = v;
    }
    if let Some(b) = s.record_iterates {
        out.record_iterates = b;
    }
    let key = |name: &str| format!("{section}.{name}");
    hessian_update(
        ctx,
        &s.hessian_update,
        key("hessian_update"),
        &mut out.hessian_update,
    )?;
    hessian_update(
        ctx,
        &s.restoration_hessian_update,
        key("restoration_hessian_update"),
        &mut out.restoration_hessian_update,
    )?;
    hessian_mode(
        ctx,
        &s.hessian_mode,
        key("hessian_mode"),
        &mut out.hessian_mode,
    )?;
    hessian_mode(
        ctx,
        &s.restoration_hessian_mode,
        key("restoration_hessian_mode"),
        &mut out.restoration_hessian_mode,
    )?;
    if let Err(e) = out.check() {
        return ctx.err(0, section, e);
    }
    Ok(out)
}

/// The real-valued overrides, each positive and finite.
fn positive_overrides(
    ctx: &Ctx<'_>,
    s: &SolverToml,
    out: &mut SqpSettings,
    section: &str,
) -> Result<(), ScenarioError> {
    for (name, val, dst) in [
        (
            "primal_tolerance",
            s.primal_tolerance,
            &mut out.primal_tolerance,
        ),
        ("dual_tolerance", s.dual_tolerance, &mut out.dual_tolerance),
        ("rho_initial", s.rho_initial, &mut out.rho_initial),
        ("rho_max", s.rho_max, &mut out.rho_max),
        (
            "initial_hessian_scale",
            s.initial_hessian_scale,
            &mut out.initial_hessian_scale,
        ),
        (
            "elastic_regularization",
            s.elastic_regularization,
            &mut out.qp.elastic_regularization,
        ),
        ("mu_min", s.mu_min, &mut out.mu_min),
        (
            "restoration_stall_decrease",
            s.restoration_stall_decrease,
            &mut out.restoration_stall_decrease,
        ),
        (
            "restoration_mu_min",
            s.restoration_mu_min,
            &mut out.restoration_mu_min,
        ),
    ] {
        if let Some(v) = val {
            if !(v.is_finite() && v > 0.0) {
                return ctx.err(
                    0,
                    format!("{section}.{name}"),
                    format!("must be positive, got {v}"),
                );
            }
            *dst = v;
        }
    }
    Ok(())
}

/// A quasi-Newton update by name into `dst` (`field` names the key in errors).
fn hessian_update(
    ctx: &Ctx<'_>,
    x: &Option<Spanned<String>>,
    field: String,
    dst: &mut HessianUpdate,
) -> Result<(), ScenarioError> {
    if let Some(s) = x {
        *dst = HessianUpdate::parse(s.get_ref()).map_or_else(
            || {
                ctx.err(
                    s.span().start,
                    field,
                    format!(
                        "unknown update '{}' (bfgs, bfgs-self-scaled, sr1)",
                        s.get_ref()
                    ),
                )
            },
            Ok,
        )?;
    }
    Ok(())
}

/// A Hessian mode by name into `dst` (`field` names the key in errors).
fn hessian_mode(
    ctx: &Ctx<'_>,
    x: &Option<Spanned<String>>,
    field: String,
    dst: &mut HessianMode,
) -> Result<(), ScenarioError> {
    if let Some(s) = x {
        *dst = HessianMode::parse(s.get_ref()).map_or_else(
            || {
                ctx.err(
                    s.span().start,
                    field,
                    format!("unknown mode '{}' (grouped, individual)", s.get_ref()),
                )
            },
            Ok,
        )?;
    }
    Ok(())
}
