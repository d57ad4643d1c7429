"""The one exception every reader, writer and builder raises for bad demonstration data.

Bad data must stop a run before training starts, with a message that says where to look: the file,
the episode (when the problem is inside one) and the array key (when one is involved), and what was
expected instead. Subclassing ValueError keeps ``except ValueError`` callers working.
"""

from __future__ import annotations


class DataError(ValueError):
  """Bad or missing demonstration data.

  Attributes mirror the message so tests and callers can check them without parsing text.
  """

  def __init__(self, path: object, expected: str, *, episode: object = None, key: str | None = None):
    self.path = str(path)
    self.episode = episode
    self.key = key
    self.expected = expected
    where = [self.path]
    if episode is not None:
      where.append(f"episode {episode}")
    if key is not None:
      where.append(f"key '{key}'")
    super().__init__(f"{', '.join(where)}: {expected}")
