//! Errors of the renderer: each names the result field, robot or file at fault.

/// What went wrong while reading a result or drawing it.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// A result field is missing or has the wrong type or value.
    #[error("result field `{field}`: {message}")]
    Field {
        /// The field's path in the result JSON (e.g. `robots[0].base.translation`).
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A robot of the result cannot be loaded or posed.
    #[error("robot '{robot}': {source}")]
    Robot {
        /// The robot's name in the result.
        robot: String,
        /// The robot layer's error.
        #[source]
        source: postura_robot::RobotError,
    },
    /// The picture cannot be drawn or written.
    #[error("{0}")]
    Image(String),
}

pub(crate) fn field(field: impl Into<String>, message: impl Into<String>) -> RenderError {
    RenderError::Field {
        field: field.into(),
        message: message.into(),
    }
}
