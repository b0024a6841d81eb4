# The two commands of the README. Both set everything up first (scripts/setup.sh).
.PHONY: setup demo test test-twin lint

setup:
	./scripts/setup.sh

# Main job: the quick reproduction of Table I (issue #7) over two training seeds per learned row,
# printed with its intervals and the paper's claims, within 10 minutes on 2 cores (issue #28). The
# rows beside it (DART, DAgger) and Fig. 5 (noise_gym) are one resumed command away (README).
demo: setup
	MUJOCO_GL=egl .venv/bin/lerobot-chopsticks reproduce --scale=quick --output_dir=outputs/quick --skip_noise_gym=true

lint: setup
	.venv/bin/ruff check .
	.venv/bin/ruff format --check .

test: lint
	MUJOCO_GL=egl .venv/bin/python -m pytest -q -n auto --dist loadfile -m "not twin_session"

# Recording sessions on the digital twin through LeRobot's CLIs (docs/ROBOT.md): real-time physics,
# servo bus and tracker in one process; on a loaded 2-core machine they failed 1 of 2 CI rehearsals
# (a missed handshake ping, then NaN actions), so they run on their own.
test-twin: setup
	MUJOCO_GL=egl .venv/bin/python -m pytest -q -p no:xdist -m twin_session
