"""read_by: one answer off a real pty by a deadline, with the pieces it came in."""

import os
import threading
import time
import tty

import pytest
import serial

from robot.suntouch.reading import read_by


@pytest.fixture
def line():
    master, slave = os.openpty()
    tty.setraw(slave)
    ser = serial.Serial(os.ttyname(slave), timeout=0.05)
    yield master, ser
    ser.close()
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


def _soon(s=0.5):
    return time.perf_counter() + s


def test_an_answer_written_at_once_is_one_piece(line):
    master, ser = line
    os.write(master, bytes(range(24)))
    assert read_by(ser, 24, _soon()) == (bytes(range(24)), 1)


def test_pieces_are_joined_and_counted(line):
    master, ser = line
    os.write(master, bytes(8))

    def rest():  # the second piece once the first has been read off the line
        while ser.in_waiting:
            time.sleep(0.0001)
        os.write(master, bytes(range(16)))

    writer = threading.Thread(target=rest)
    writer.start()
    got, pieces = read_by(ser, 24, _soon(2.0))
    writer.join()
    assert got == bytes(8) + bytes(range(16)) and pieces == 2


def test_the_deadline_gives_a_short_read_and_leaves_the_rest(line):
    master, ser = line
    assert read_by(ser, 24, _soon(0.01)) == (b"", 0)
    os.write(master, bytes(10))
    assert read_by(ser, 24, _soon(0.01)) == (bytes(10), 1)
    os.write(master, bytes(30))
    got, _ = read_by(ser, 24, _soon())
    assert len(got) == 24 and ser.in_waiting == 6


def test_bytes_waiting_are_read_even_past_the_deadline(line):
    master, ser = line
    os.write(master, bytes(24))
    assert read_by(ser, 24, _soon(-1.0)) == (bytes(24), 1)


def test_an_unplugged_adapter_is_a_serial_exception(line):
    master, ser = line
    os.close(master)
    with pytest.raises(serial.SerialException):
        read_by(ser, 24, _soon())


def test_a_closed_port_is_refused():
    ser = serial.Serial()
    with pytest.raises(serial.PortNotOpenError):
        read_by(ser, 24, _soon())
