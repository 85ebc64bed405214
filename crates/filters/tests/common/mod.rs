pub mod sim_scenes;
