// The run folder's file system side: directories, and FILE* handles that
// close themselves (also when an exception unwinds past them).
#pragma once
#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <string>

namespace cbla::sim {

// Creates `path` and its parents; throws std::runtime_error if it is not a
// directory afterwards.
void make_dir(const std::string& path);

// The name of some entry of folder `dir` other than . and ..; "" when it is
// empty or missing (a run folder that would be reused).
std::string first_entry(const std::string& dir);

// `content` as the file `path`, written beside it and renamed over it (a
// planted link is replaced, never followed); throws std::runtime_error.
void write_file_atomically(const std::string& path, const std::string& content);

// An open C stream, closed by the destructor. Empty (false) if it could not
// be opened. Header-only: the suites use it through file_config_store.h.
class File {
 public:
  File() = default;
  // fopen(path, mode); check with `if (file)`.
  static File open(const std::string& path, const char* mode) { return File(std::fopen(path.c_str(), mode)); }
  // A new file for writing in place of whatever `path` names (a file, or a
  // planted symbolic or hard link, which is removed, its target untouched);
  // throws std::runtime_error("cannot write PATH...").
  static File create(const std::string& path) {
    // unlink() removes a planted symbolic or hard link itself, and
    // O_EXCL | O_NOFOLLOW refuses one that reappears before the open.
    if (::unlink(path.c_str()) != 0 && errno != ENOENT) throw std::runtime_error("cannot write " + path);
    const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
    if (fd < 0) throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
    std::FILE* f = ::fdopen(fd, "w");
    if (f == nullptr) {
      ::close(fd);
      throw std::runtime_error("cannot write " + path);
    }
    return File(f);
  }
  // An existing file, read-only or read-write, never through a symbolic
  // link (ELOOP); empty with *error = errno if it cannot be opened.
  static File open_existing(const std::string& path, bool for_writing, int* error = nullptr) {
    const int fd = ::open(path.c_str(), (for_writing ? O_RDWR : O_RDONLY) | O_NOFOLLOW | O_CLOEXEC);
    if (fd < 0) {
      if (error != nullptr) *error = errno;
      return File();
    }
    std::FILE* f = ::fdopen(fd, for_writing ? "r+b" : "rb");
    if (f == nullptr) {
      if (error != nullptr) *error = errno;
      ::close(fd);
    }
    return File(f);
  }

  explicit operator bool() const { return handle_ != nullptr; }
  std::FILE* get() const { return handle_.get(); }
  // Closes now (the destructor would, without a result); false if the
  // stream could not be flushed or closed.
  [[nodiscard]] bool close() {
    std::FILE* f = handle_.release();
    return f == nullptr || std::fclose(f) == 0;
  }

 private:
  struct Closer {
    void operator()(std::FILE* f) const { std::fclose(f); }
  };
  explicit File(std::FILE* f) : handle_(f) {}
  std::unique_ptr<std::FILE, Closer> handle_;
};

}  // namespace cbla::sim
