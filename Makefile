# The two commands of the README. Both set everything up first (scripts/setup.sh).
.PHONY: setup demo test lint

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
	MUJOCO_GL=egl .venv/bin/python -m pytest -q -n auto --dist loadfile
