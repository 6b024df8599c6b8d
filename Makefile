# The two commands of the README:  `make demo`  and  `make test`.
# Everything else here is how they install what they need (pinned: requirements.lock,
# viewer/package-lock.json), so a fresh clone on a fresh machine needs nothing by hand.
PY      ?= python3.11
VENV    := .venv
VPY     := $(VENV)/bin/python
STAMP   := $(VENV)/.installed

.PHONY: demo test install clean

$(STAMP): requirements.lock pyproject.toml
	$(PY) -m venv $(VENV)
	$(VPY) -m pip install -q --upgrade pip
	$(VPY) -m pip install -q -r requirements.lock
	$(VPY) -m pip install -q --no-deps -e .
	touch $(STAMP)

install: $(STAMP)

## The main job on built-in default content.
demo: $(STAMP)
	bash scripts/viewer-build.sh
	$(VENV)/bin/takigi demo --out out/demo

## The whole test suite (slow suites included: they are marked, not skipped), after the
## fit's kernel tests under each other vector width this CPU can run (scripts/test_vector_widths.py),
## with the default bundle's materials built in the background meanwhile (scripts/test-run.sh,
## docs/testing.md).
test: $(STAMP)
	VPY=$(VPY) bash scripts/test-run.sh

clean:
	rm -rf $(VENV) out
