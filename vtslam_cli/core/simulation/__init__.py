"""The simulator: procedural offices, COLD scenes, routes, ray-cast rendering and simulated odometry."""
