use thiserror::Error;

#[derive(Debug, Error)]
pub enum EngineError {
    #[error("the {field} field became non-finite at step {step} (t = {time:.6}): the run blew up; lower time.dt or check the scene")]
    Blowup { step: u64, time: f64, field: &'static str },
    #[error("{0}")]
    Invalid(String),
}
