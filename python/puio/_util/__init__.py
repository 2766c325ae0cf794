"""Private helpers shared by every subpackage; nothing here is public API.

:mod:`.validate`
    Argument checks that name the argument (numbers, arrays, choices).
:mod:`.files`
    Atomic writes (a temporary file renamed over the target).
:mod:`.memory`
    Refusing a request whose dense arrays would not fit in memory.
:mod:`.progress`
    Progress bars and callbacks of long runs.
"""
