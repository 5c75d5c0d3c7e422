"""Lock-step: hold the servo's answer until its command writer is matched (ROS-free).

A reliable volatile writer drops what it publishes before a reader is
matched, and a lock-stepped bridge would then wait out its timeout for the
first state. Discovery is not symmetric: the bridge may see the servo before
the servo's writer has matched the bridge's reader. So until the command
writer has a match, the latest answer is held and re-offered by a poll.
"""


class AnswerGate:
    """Whether a cycle's answer goes out now, or is held for the first match.

    Args:
        hold_until_matched: True in lock-step; False publishes every answer at once.
    """

    def __init__(self, hold_until_matched):
        self.open = not hold_until_matched
        self.holding = False

    def answer(self, matched):
        """A cycle has an answer; ``matched()`` tells whether the writer has a reader.

        ``matched`` is only called while the gate is closed.

        Returns:
            bool: True: publish it now (the gate is open from now on); False:
            it is held until :meth:`poll` releases it.
        """
        if self.open or matched():
            self.open = True
            self.holding = False
            return True
        self.holding = True
        return False

    def poll(self, matched):
        """Re-offer a held answer.

        Returns:
            bool: True: publish the held answer now (the gate opens).
        """
        if not self.holding or not matched():
            return False
        self.open = True
        self.holding = False
        return True
