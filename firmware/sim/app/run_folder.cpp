#include "run_folder.h"

#include <sys/stat.h>

#include <stdexcept>

namespace cbla::sim {

void make_dir(const std::string& path) {
  std::string cur;
  for (size_t i = 0; i <= path.size(); ++i) {
    if (i == path.size() || path[i] == '/') {
      if (!cur.empty()) ::mkdir(cur.c_str(), 0755);
    }
    if (i < path.size()) cur += path[i];
  }
  struct stat st;
  if (stat(path.c_str(), &st) != 0 || !S_ISDIR(st.st_mode)) throw std::runtime_error("cannot create directory " + path);
}

File File::open(const std::string& path, const char* mode) { return File(std::fopen(path.c_str(), mode)); }

File File::create(const std::string& path) {
  File f = open(path, "w");
  if (!f) throw std::runtime_error("cannot write " + path);
  return f;
}

}  // namespace cbla::sim
