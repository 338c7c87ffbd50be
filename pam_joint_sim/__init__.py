"""Plant simulator: valves, muscles, joint and sensors of the antagonistic pneumatic joint."""
