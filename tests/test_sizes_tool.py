"""tools/sizes.py measures functions and classes with ast."""

from __future__ import annotations

from tools.sizes import spans_of

SOURCE = '''
class A:
    def one(self) -> int:
        return 1

    @property
    def two(self) -> int:
        x = 1
        return x + 1


def top() -> None:
    def inner() -> None:
        pass
'''


def test_spans_count_lines_with_decorators_and_methods() -> None:
    spans = {s.name: s for s in spans_of(SOURCE, "m")}
    assert spans["m:A"].kind == "class" and spans["m:A"].methods == 2
    assert spans["m:A"].lines == 8
    assert spans["m:A.two"].lines == 4
    assert spans["m:top"].lines == 3
    assert spans["m:top.inner"].lines == 2
