//! One module per subcommand.
pub mod batch;
pub mod cloud;
pub mod collide;
pub mod convert;
pub mod decode;
pub mod demo;
pub mod experiment;
pub mod filter;
pub mod inspect;
pub mod map;
pub mod map_info;
pub mod plan;
pub mod run;
pub mod scenario;
pub mod simulate;
