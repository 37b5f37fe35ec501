"""The environment's doc page has one text: the class docstring is the README's section."""
import inspect
import re
from pathlib import Path

from towcable_env.env import CableRendezvousEnv

README = Path(__file__).resolve().parents[1] / "README.md"


def test_env_docstring_is_the_readme_section():
    readme = README.read_text()
    section = readme[readme.index("### Description"):readme.index("### Vectorized")].rstrip()
    docstring = re.sub(r"^## ", "### ", inspect.cleandoc(CableRendezvousEnv.__doc__), flags=re.M)
    assert docstring == section, ("README.md's CableRendezvous-v0 section (Description to Version History) and "
                                  "CableRendezvousEnv's docstring must say the same: edit both")


def test_docstring_has_gymnasiums_sections_in_order():
    headings = re.findall(r"^## (.+)$", inspect.cleandoc(CableRendezvousEnv.__doc__), flags=re.M)
    assert headings == ["Description", "Action Space", "Observation Space", "Rewards", "Starting State",
                        "Episode End", "Arguments", "Version History"]


def test_delivery_docstring_is_its_readme_section_in_gymnasiums_order():
    from towcable_env.delivery_env import CableDeliveryEnv

    readme = README.read_text()
    start = readme.index("## The environment: `CableDelivery-v0`")
    section = readme[readme.index("### Description", start):readme.index("## The model", start)].rstrip()
    doc = inspect.cleandoc(CableDeliveryEnv.__doc__)
    assert re.sub(r"^## ", "### ", doc, flags=re.M) == section, (
        "README.md's CableDelivery-v0 section and CableDeliveryEnv's docstring must say the same: edit both")
    assert re.findall(r"^## (.+)$", doc, flags=re.M) == [
        "Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End", "Arguments",
        "Version History"]
