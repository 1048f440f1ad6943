"""Example user envs, registered with gymnasium on import (`--env-module pixel_fans.examples.X`)."""
