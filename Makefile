# linefollow: `make run` trains on the race track and drives it, `make test` runs the tests.
# Both create .venv themselves. PYTHON must be 3.10 or newer.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
RUN    ?= runs/demo
SEED   ?= 0
# Debian's ROS 1 (rospy) is built for Debian's Python; a venv reaches it through this file. It
# is taken away during pip installs (pip would count Debian's packages as installed) and put
# back after them whenever Debian's rospy is there (make ros-deps installs it).
ROS_PTH = $(shell $(BIN)/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])' 2>/dev/null)/debian-ros.pth
ROS_LINK = if [ -d /usr/lib/python3/dist-packages/rospy ]; then echo /usr/lib/python3/dist-packages > "$(ROS_PTH)"; fi

.PHONY: run test bench ros-deps clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# Core: numpy, gymnasium, numba, matplotlib.
# The package's bytecode is written here, as pip does for a wheel: an editable install leaves
# it to Python, which never writes it where PYTHONDONTWRITEBYTECODE is set (many containers,
# this machine), and every command then compiled the package's modules again (about 50 ms).
$(VENV)/.core: pyproject.toml | $(BIN)/python
	rm -f "$(ROS_PTH)"
	$(BIN)/pip install -q -e '.[fast,plot]'
	$(BIN)/python -m compileall -q src/linefollow
	@$(ROS_LINK)
	touch $@

# Everything the tests use. torch==2.13.0 first: it is the CPU wheel here, and anything that
# depends on torch installed before it would pull a multi-GB CUDA build.
$(VENV)/.full: $(VENV)/.core
	rm -f "$(ROS_PTH)"
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[fast,plot,dqn,ros,sb3,human,tensorboard,video,test,sweep,mujoco]'
	@$(ROS_LINK)
	touch $@

run: $(VENV)/.core
	$(BIN)/linefollow train --track race_city --episodes 2000 --seed $(SEED) --out $(RUN)
	$(BIN)/linefollow drive --q-table $(RUN)/q_table.npy --laps 3 --out $(RUN)
	$(BIN)/linefollow plot $(RUN)

test: $(VENV)/.full
	@$(ROS_LINK)
	bash scripts/gl-deps.sh
	$(BIN)/ruff check src tests scripts
	$(BIN)/python -m pytest -q -ra -n 2 --dist loadgroup

bench: $(VENV)/.full
	$(BIN)/linefollow bench

# Debian's ROS 1 packages (python3-rospy, ros-core, message packages), then the venv link.
ros-deps: $(VENV)/.full
	bash scripts/ros-deps.sh $(VENV)

clean:
	rm -rf $(VENV) runs .pytest_cache
