"""The one exception a user's mistake raises: it names the file, the key and the problem."""


class YkgenError(Exception):
    """A user-facing error. The command line prints it without a traceback and exits 2."""

    def __init__(self, problem, file=None, key=None):
        self.problem = problem
        self.file = None if file is None else str(file)
        self.key = key
        super().__init__(str(self))

    def __str__(self):
        where = []
        if self.file:
            where.append(self.file)
        if self.key:
            where.append(f"key '{self.key}'")
        return (": ".join([", ".join(where), self.problem]) if where else self.problem)

    def __reduce__(self):
        # rebuilt whole when it crosses a process boundary (the parallel sizing jobs)
        return (YkgenError, (self.problem, self.file, self.key))

    def located(self, file=None, key=None):
        """The same error with a file and key filled in where they were still unknown."""
        return YkgenError(self.problem, self.file or file, self.key or key)


def did_you_mean(word, options):
    """' (did you mean 'x'?)' for a near miss among ``options``, else ''."""
    import difflib
    close = difflib.get_close_matches(str(word), [str(o) for o in options], n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""
