"""The closed loop's one body: the compiled plugin's loop is the built-in loop's source with the plugin's
lines in the controller's slots (their equality in every bit: tests/controllers/test_compiled_plugins.py)."""

import ast
import inspect

from neuralpd.pipeline import loop


def _lines_outside_slots(text: str) -> list[str]:
    out, inside = [], False
    for line in text.splitlines():
        marker = line.strip()
        if marker.startswith("# controller slot: "):
            inside = True
        elif marker == "# end slot":
            inside = False
        elif not inside:
            out.append(line)
    return out


def test_the_plugin_loop_is_the_builtin_loop_with_the_plugins_lines_in_its_slots():
    source = inspect.getsource(loop._compiled_loop.py_func)
    named = [
        line.strip().removeprefix("# controller slot: ") for line in source.splitlines() if "controller slot:" in line
    ]
    assert named == list(loop.PLUGIN_SLOTS) and source.count("# end slot") == len(named)
    text = loop.plugin_loop_text("from neuralpd.pipeline.loop import _no_weights as write_weights", cache=False)
    ast.parse(text)  # the generated module is Python
    generated = text[text.index("def plugin_loop(") :].splitlines()
    slot_lines = {line for body in loop.PLUGIN_SLOTS.values() for line in body.splitlines()}
    shared = [line for line in generated if line not in slot_lines]
    builtin = _lines_outside_slots(source[source.index("def _compiled_loop(") :])
    assert shared == [builtin[0].replace("_compiled_loop", "plugin_loop"), *builtin[1:]]
