//! One episode in the loop: the closed-loop environment ([`mod@env`]: world, sensor rig,
//! observation history), the episode [`monitor`] (route progress and errors, off-road
//! events, collisions), the [`policy`] interface, the privileged [`expert`] and the evaluation-time
//! perturbations of the route context ([`route_context`]), a policy made worse on purpose
//! ([`degrade`]); what the policy sees as
//! pictures ([`pictures`]).

pub mod degrade;
pub mod env;
pub mod expert;
pub mod monitor;
pub mod pictures;
pub mod policy;
pub mod route_context;
mod start;
