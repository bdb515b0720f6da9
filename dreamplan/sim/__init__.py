"""The simulated tabletop: scene layout and MJCF (scene), loading and checking scene files
(loader), the MuJoCo simulation (simulator), the workspace camera (camera) and the arm's
kinematics (kinematics). Import the modules; this package imports nothing."""
