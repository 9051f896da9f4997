//! The scenarios a backend offers: [`Scenario`] (id, description, accepted parameters,
//! constructor) and [`MakeFn`]. Re-exported at the crate root (`eftb_api::Scenario`).

use crate::{Env, EnvError, ParamReader, ParamSpec, Params};

/// Builds an environment from resolved parameters.
pub type MakeFn = fn(&Params) -> Result<Box<dyn Env>, EnvError>;

/// One named scenario a backend offers, as `eftb envs` lists it.
#[derive(Clone)]
pub struct Scenario {
    /// `backend/scenario`, e.g. `mpe/simple_spread`.
    pub id: String,
    /// One line for `eftb envs`: what the scenario is and where it comes from.
    pub description: String,
    /// Every parameter [`Scenario::build`] accepts; any other key is refused.
    pub params: Vec<ParamSpec>,
    /// The constructor, called with parameters already checked against `params`.
    pub make: MakeFn,
}

impl Scenario {
    /// Build with user parameters, refusing unknown keys.
    pub fn build(&self, params: &Params) -> Result<Box<dyn Env>, EnvError> {
        ParamReader::new(params, &self.params)?;
        (self.make)(params)
    }
}

impl std::fmt::Debug for Scenario {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scenario").field("id", &self.id).finish()
    }
}
