pub mod hermite_fe;
