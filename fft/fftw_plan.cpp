#include "fft/fftw_plan.hpp"

#include <fcntl.h>
#include <fftw3.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace tomo {

namespace {
std::mutex& planner_mutex() {
  static std::mutex m;
  return m;
}
void init_threads_once() {
  static const bool done = [] {
    fftw_init_threads();
    fftwf_init_threads();
    return true;
  }();
  (void)done;
}
// The plans the engine measured in this process (FFTW wisdom text), one per precision;
// guarded by the planner lock.
template <class T>
std::string& engine_wisdom() {
  static std::string w;
  return w;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    if (!std::filesystem::exists(path)) return {};
    throw std::runtime_error("FFT wisdom file '" + path +
                             "': cannot be read: " + std::strerror(errno));
  }
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// Writes `text` to `path` through a temporary file and a rename, so that a reader never sees
// half a file.
void write_file(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.close();
    if (!out)
      throw std::runtime_error("FFT wisdom file '" + path + "': cannot write '" + tmp +
                               "': " + std::strerror(errno));
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    throw std::runtime_error("FFT wisdom file '" + path + "': cannot replace it: " + ec.message());
  }
}

struct FreeWisdom {
  void operator()(char* p) const { std::free(p); }
};

template <class T>
std::string exported_wisdom() {
  const std::unique_ptr<char, FreeWisdom> w(FftwTraits<T>::export_wisdom());
  return w ? canonical_wisdom(w.get()) : std::string();
}

}  // namespace

std::string canonical_wisdom(const std::string& text) {
  // "(fftw-3.x fftw_wisdom #x.. ..\n  (entry)\n  (entry)\n)\n": sort the entry lines.
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  if (lines.size() < 3) return text;
  std::sort(lines.begin() + 1, lines.end() - 1);
  std::string out;
  for (const std::string& line : lines) out += line + '\n';
  return out;
}

std::unique_lock<std::mutex> lock_fftw_planner() {
  std::unique_lock<std::mutex> lock(planner_mutex());
  init_threads_once();
  return lock;
}

namespace {

// The wisdom file's path is checked before anything is created: a regular file or none yet,
// in a folder that exists. A refused path leaves no file behind.
void check_wisdom_path(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path p(path);
  const auto status = fs::status(p, ec);
  if (fs::exists(status) && !fs::is_regular_file(status))
    throw std::invalid_argument("FFT wisdom file '" + path +
                                "': not a regular file (a wisdom file, or a path for a new one)");
  const fs::path dir = p.has_parent_path() ? p.parent_path() : fs::path(".");
  if (!fs::is_directory(dir, ec))
    throw std::invalid_argument("FFT wisdom file '" + path + "': no folder '" + dir.string() +
                                "' to write it in");
}

// An exclusive advisory lock shared by the processes that plan from one wisdom file: they take
// turns reading, measuring and rewriting it. The lock file is the engine's own, in the system's
// temporary folder, named by the file's absolute path (never beside the file, where it could
// meet another program's files).
int lock_wisdom_file(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const std::string key = fs::weakly_canonical(fs::absolute(path, ec), ec).string();
  char name[64];
  std::snprintf(name, sizeof name, "tomo-fftw-wisdom-%016zx.lock", std::hash<std::string>{}(key));
  const std::string lock_path = (fs::temp_directory_path(ec) / name).string();
  // Shared by every user of the file (0666 less the umask; flock works on a read-only
  // descriptor, for a lock file another user made), never through a link.
  int fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0666);
  if (fd < 0 && errno == EACCES) fd = ::open(lock_path.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
  if (fd < 0)
    throw std::runtime_error("FFT wisdom file '" + path + "': cannot open its lock file '" +
                             lock_path + "': " + std::strerror(errno));
  while (::flock(fd, LOCK_EX) != 0) {
    if (errno == EINTR) continue;
    const int e = errno;
    ::close(fd);
    throw std::runtime_error("FFT wisdom file '" + path + "': cannot lock '" + lock_path +
                             "': " + std::strerror(e));
  }
  return fd;
}

std::string first_line(const std::string& text) {
  const std::string line = text.substr(0, text.find('\n'));
  return line.size() > 80 ? line.substr(0, 80) + "..." : line;
}

}  // namespace

template <class T>
FftwPlanningSession<T>::FftwPlanningSession(const FftPlanning& planning)
    : lock_(lock_fftw_planner()),
      planning_(planning),
      flags_(planning.measure || !planning.wisdom_file.empty() ? FFTW_MEASURE : FFTW_ESTIMATE) {
  using Traits = FftwTraits<T>;
  if (!planning_.wisdom_file.empty()) {
    check_wisdom_path(planning_.wisdom_file);  // before any lock or file
    file_lock_ = lock_wisdom_file(planning_.wisdom_file);
    try {
      file_wisdom_ = read_file(planning_.wisdom_file);
    } catch (...) {
      ::close(file_lock_);
      throw;
    }
  }
  saved_ = Traits::export_wisdom();
  saved_threads_ = Traits::planner_threads();
  Traits::forget_wisdom();
  if (!planning_.wisdom_file.empty()) {
    if (!file_wisdom_.empty() && !Traits::import_wisdom(file_wisdom_.c_str())) {
      restore();
      throw std::invalid_argument(
          "FFT wisdom file '" + planning_.wisdom_file + "': not FFTW wisdom for " + Traits::kName +
          " precision from this FFTW (" + Traits::version() +
          "; float and double need a file each): it begins '" + first_line(file_wisdom_) + "'");
    }
  } else if (planning_.measure && !engine_wisdom<T>().empty() &&
             !Traits::import_wisdom(engine_wisdom<T>().c_str())) {
    restore();
    throw std::logic_error("FftwPlanningSession: the engine's own measured plans do not import");
  }
}

template <class T>
void FftwPlanningSession<T>::commit() {
  if (flags_ != FFTW_MEASURE) return;
  std::string now = exported_wisdom<T>();
  if (!planning_.wisdom_file.empty()) {
    if (now != canonical_wisdom(file_wisdom_)) write_file(planning_.wisdom_file, now);
    file_wisdom_ = std::move(now);
  } else {
    engine_wisdom<T>() = std::move(now);
  }
}

template <class T>
void FftwPlanningSession<T>::restore() noexcept {
  using Traits = FftwTraits<T>;
  Traits::forget_wisdom();
  if (saved_ != nullptr) Traits::import_wisdom(saved_);
  std::free(saved_);
  saved_ = nullptr;
  Traits::threads(saved_threads_);
  if (file_lock_ >= 0) ::close(file_lock_);  // releases the advisory lock
  file_lock_ = -1;
}

template <class T>
FftwPlanningSession<T>::~FftwPlanningSession() {
  restore();
}

template class FftwPlanningSession<float>;
template class FftwPlanningSession<double>;

template <class T>
FftwPlan2d<T>::FftwPlan2d(int nx, int ny, int howmany, T* real, std::complex<T>* spectrum,
                          int threads, const FftPlanning& planning) {
  FftwPlanningSession<T> session(planning);
  Traits::threads(threads);
  const int n[2] = {ny, nx};
  const int real_dist = nx * ny;
  const int spec_dist = (nx / 2 + 1) * ny;
  auto* c = reinterpret_cast<typename Traits::Complex*>(spectrum);
  // FFTW_MEASURE overwrites the arrays while planning: callers plan before filling them.
  const unsigned flags = session.flags();
  forward_ =
      Traits::many_r2c(2, n, howmany, real, nullptr, 1, real_dist, c, nullptr, 1, spec_dist, flags);
  inverse_ = Traits::many_c2r(2, n, howmany, c, nullptr, 1, spec_dist, real, nullptr, 1, real_dist,
                              flags | FFTW_DESTROY_INPUT);
  try {
    if (forward_ == nullptr || inverse_ == nullptr)
      throw std::runtime_error("FFTW planning failed");
    session.commit();
  } catch (...) {
    destroy_plans();  // the session still holds the planner lock
    throw;
  }
}

template <class T>
void FftwPlan2d<T>::destroy_plans() noexcept {
  if (forward_ != nullptr) Traits::destroy(forward_);
  if (inverse_ != nullptr) Traits::destroy(inverse_);
  forward_ = inverse_ = nullptr;
}

template <class T>
FftwPlan2d<T>::~FftwPlan2d() {
  const auto lock = lock_fftw_planner();
  destroy_plans();
}

template class FftwPlan2d<float>;
template class FftwPlan2d<double>;

}  // namespace tomo
