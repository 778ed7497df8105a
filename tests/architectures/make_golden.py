"""Regenerate the golden trajectory of tests/architectures/test_paper_circuit.py (only after a deliberate change)."""

import json

from neurobody.architectures import PaperConfig
from tests.architectures.test_paper_circuit import GOLDEN, PHASES, golden_values, paper_run

if __name__ == "__main__":
    GOLDEN.write_text(json.dumps(golden_values(paper_run(PaperConfig(), PHASES, 30.0))))
    print(f"wrote {GOLDEN}")
