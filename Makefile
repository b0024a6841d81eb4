# The two commands of the README. Both set everything up first (scripts/setup.sh).
.PHONY: setup demo test lint

setup:
	./scripts/setup.sh

# Main job: the quick reproduction of the paper (issue #7), printing Table I at the end and the
# rows of the interactive baselines (DART, DAgger; issue #11) beside it.
demo: setup
	MUJOCO_GL=egl .venv/bin/lerobot-chopsticks reproduce --scale=quick --output_dir=outputs/quick --extra_agents='[dart,dagger]'

lint: setup
	.venv/bin/ruff check .
	.venv/bin/ruff format --check .

test: lint
	MUJOCO_GL=egl .venv/bin/python -m pytest -q -n auto --dist loadfile
