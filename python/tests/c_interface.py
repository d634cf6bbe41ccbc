"""The shared C library (libtomo_c.so) through ctypes, with the prototypes the tests call: the
C interface the Python module and tomo reconstruct are compared with, bit for bit."""
import ctypes


def load(path):
    """libtomo_c.so at `path`, its functions typed."""
    c = ctypes.CDLL(path)
    handle_p = ctypes.POINTER(ctypes.c_void_p)
    c.tomo_rtc_create_from_file.argtypes = [ctypes.c_char_p, ctypes.c_void_p, ctypes.c_int,
                                            ctypes.c_void_p, handle_p]
    c.tomo_rtc_reconstruct.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                                       ctypes.c_void_p]
    c.tomo_rtc_science.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p,
                                   ctypes.c_size_t]
    c.tomo_rtc_layers.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
    c.tomo_rtc_n_unknowns.argtypes = [ctypes.c_void_p]
    c.tomo_rtc_n_unknowns.restype = ctypes.c_size_t
    c.tomo_rtc_destroy.argtypes = [ctypes.c_void_p]
    return c
