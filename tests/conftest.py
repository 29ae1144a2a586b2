"""Suite-wide settings.

Property tests draw the same examples on every run (`derandomize`): the suite is the gate a
submission must pass, so a rare example must not make it fail on one run and pass on the
next. A property worth exploring further is run by hand with `--hypothesis-seed=random`
or `HYPOTHESIS_PROFILE=explore`.

Console tests run with Textual's animations off (`TEXTUAL_ANIMATIONS=none`, read when textual
is first imported): a tab's sliding underline and animated scrolling end where they would
anyway, and a pilot waiting for them made a tab switch cost 0.45 s instead of 0.15 s.
"""

from __future__ import annotations

import os

os.environ.setdefault("TEXTUAL_ANIMATIONS", "none")

from hypothesis import settings  # noqa: E402

settings.register_profile("gate", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "gate"))
