//! Protocol-level simulator of the UR10 controller and the Net F/T box (`tfa-sim`).
