"""The statechart drawn by python-statemachine (Mermaid ``stateDiagram-v2``; pydot/graphviz are not
installed here, so no SVG).  ``python -m cellctl.fsm.diagram`` prints it for docs/daemon.md.

The generic entry/exit hooks every state has (``on_enter_state``/``on_exit_state``) are replaced by each
state's declared safe exit (:data:`cellctl.fsm.chart.SAFE_EXITS`).
"""

from __future__ import annotations

import re

from statemachine.contrib.diagram import MermaidGraphMachine

from cellctl.fsm.chart import SAFE_EXITS, CellChart

__all__ = ["chart_mermaid"]


def chart_mermaid() -> str:
    lines = []
    for line in MermaidGraphMachine(CellChart)().splitlines():
        m = re.match(r"^(\s*)(\w+) : (entry|exit) / (.*)$", line)
        if m:
            indent, sid, kind, actions = m.groups()
            rest = [a.strip() for a in actions.split(",") if a.strip() not in ("on_enter_state", "on_exit_state")]
            if kind == "exit":
                lines.append(f"{indent}{sid} : safe exit / {SAFE_EXITS[sid]}")
            elif rest:
                lines.append(f"{indent}{sid} : entry / {', '.join(rest)}")
            continue
        lines.append(line.rstrip())
    return "\n".join(lines).rstrip() + "\n"


if __name__ == "__main__":
    print(chart_mermaid(), end="")
