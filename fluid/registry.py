"""Registries of numerical methods as data (advection.LIMITERS, integrators.TIME_INTEGRATORS):
each entry has a `name` and a `source` (its citation); tests iterate over a registry, so an
entry added here is tested without a new test."""


class Registry(dict):
    """name -> entry, in the order given; `what` names the setting the entries are chosen by."""

    def __init__(self, what, entries):
        super().__init__((entry.name, entry) for entry in entries)
        self.what = what

    def entry(self, name):
        """The entry called `name`; a ValueError naming the registered ones otherwise."""
        if name not in self:
            raise ValueError(f"{self.what} must be one of {tuple(self)} (got {name!r})")
        return self[name]
