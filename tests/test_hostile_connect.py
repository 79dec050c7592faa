"""``--connect`` with an empty, malformed or unreachable URL: one line that names the URL and the
cause (it said "cannot create the recording None: ConnectionError: ..."; an empty URL recorded
nothing, silently)."""

import pytest

from particledyn import cli
from particledyn.recorder import Recorder, RecordingError


@pytest.mark.parametrize("url,match", [
    ("", "--connect is empty: give a URL such as rerun+http://127.0.0.1:9876/proxy"),
    ("   ", "--connect is empty"),
    ("not a url", "cannot start the recording: 'not a url' is not a gRPC URL"),
    ("rerun+http://127.0.0.1:9/proxy", "cannot start the recording: no Rerun viewer or server listens at "
                                       "rerun+http://127.0.0.1:9/proxy"),
])
def test_a_bad_connect_url_is_one_line_naming_it(capsys, url, match):
    assert cli.main(["run", "rope", "--size", "4", "--steps", "2", "--quiet", "--connect", url]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err
    assert "None" not in err[0] and "ConnectionError" not in err[0], err[0]


def test_the_recorder_names_the_url_not_the_missing_path():
    with pytest.raises(RecordingError) as info:
        Recorder(None, connect="not a url")
    assert str(info.value).startswith("'not a url' is not a gRPC URL"), str(info.value)
    assert info.value.path == "not a url"
