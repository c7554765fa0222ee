//! Force/torque sources behind one trait: ATI Net F/T, the UR built-in sensor.
