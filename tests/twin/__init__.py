"""Digital twins of the robot's hardware for the tests (issue 30 part 3): emulated devices that the
real driver code talks to over real I/O (a pseudo-terminal, a UDP socket), the physics from the
project's MuJoCo scene. Test-only code: nothing in the wheel imports it."""
