# The two commands a newcomer needs: `make demo` and `make test`. Both set up first (quick when done).
PY := .venv/bin/python
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: setup demo test bench evaluate figures clean

setup:
	@mkdir -p log && bash scripts/setup.sh

demo: setup
	@$(PY) -m iprompt_ros.cli.demo

# Here every test runs: a missing test-only library fails the run instead of skipping its tests.
test: setup
	@IPROMPT_REQUIRE_TEST_DEPS=1 $(PY) -m pytest -q -p no:cacheprovider test

bench: setup
	@$(PY) bench/plan_bench.py

evaluate: setup
	@$(PY) -m iprompt_ros.cli.evaluate --random 50 --seed 0

# The package's own Fig. 7 and Table I: the bundled fig7a-c scenes picked, recorded and reported.
figures: setup
	@rm -rf runs/figures && $(PY) -m iprompt_ros.cli.demo --scenes fig7a,fig7b,fig7c \
		--output runs/figures/bag
	@$(PY) -m iprompt_ros.cli.report runs/figures/bag/rosbag2_* --plots runs/figures \
		| tee runs/figures/table_i.md

clean:
	rm -rf build install log .venv
