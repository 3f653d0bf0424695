#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "dsmloop/util/options.h"
#include "dsmloop/util/options_io.h"

namespace dsmloop {
namespace {

struct Inner {
  double huber = 9.0;
  template <class V>
  void visit(V& v) { v("huber", huber); }
  void check() const { requireOption(huber > 0, "inner.huber", "must be > 0"); }
};
struct Outer {
  int levels = 4;
  bool flag = false;
  std::string name = "x";
  Inner inner;
  template <class V>
  void visit(V& v) { v("levels", levels); v("flag", flag); v("name", name); v("inner", inner); }
  void check() const { inner.check(); requireOption(levels >= 1, "levels", "must be >= 1"); }
};

std::string writeTemp(const std::string& text) {
  static int n = 0;
  const auto p = std::filesystem::temp_directory_path() / ("dsmloop_opt_" + std::to_string(::getpid()) + "_" + std::to_string(n++) + ".yaml");
  std::ofstream(p) << text;
  return p.string();
}

TEST(Options, YamlRoundTrip) {
  Outer o;
  o.levels = 6; o.flag = true; o.name = "abc"; o.inner.huber = 2.5;
  const std::string path = writeTemp(jsonToYaml(optionsToJson(o)));
  Outer back;
  loadOptionsFile(path, back);
  EXPECT_EQ(back.levels, 6);
  EXPECT_TRUE(back.flag);
  EXPECT_EQ(back.name, "abc");
  EXPECT_DOUBLE_EQ(back.inner.huber, 2.5);
}

TEST(Options, UnknownKeyIsRejected) {
  Outer o;
  EXPECT_THROW(loadOptionsFile(writeTemp("levels: 3\nlevles: 4\n"), o), InputError);
  EXPECT_THROW(loadOptionsFile(writeTemp("inner:\n  hubr: 1\n"), o), InputError);
}

TEST(Options, BadValuesAreRejected) {
  Outer o;
  EXPECT_THROW(loadOptionsFile(writeTemp("levels: 0\n"), o), InputError);
  EXPECT_THROW(loadOptionsFile(writeTemp("inner:\n  huber: .nan\n"), o), InputError);
  EXPECT_THROW(loadOptionsFile(writeTemp("levels: abc\n"), o), InputError);
  EXPECT_THROW(loadOptionsFile(writeTemp("flag: 3\n"), o), InputError);
  EXPECT_THROW(loadOptionsFile("/nonexistent/file.yaml", o), InputError);
  EXPECT_THROW(loadOptionsFile(writeTemp("levels: [1, 2\n"), o), InputError);
}

// Found by fuzzing (fuzz/corpus/config/regression-huge-integer): a number beyond an option's type
// (queue_capacity: 2555...5, read as the double 2.6e90) was converted to int, which is undefined
// behaviour, and became some value; a fraction given to an integer option was cut silently.
struct Numbers {
  int i = 1;
  uint32_t u = 1;
  float f = 1;
  double d = 1;
  std::vector<int> list{1};
  template <class V>
  void visit(V& v) { v("i", i); v("u", u); v("f", f); v("d", d); v("list", list); }
  void check() const {}
};

TEST(Options, NumbersMustFitTheOptionsType) {
  auto error = [](const std::string& yaml) {
    Numbers n;
    try {
      optionsFromJson(parseYaml(yaml, "n.yaml"), n);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  for (const char* bad : {"i: 2555555555555555555555555555555555555555\n", "i: 2147483648\n", "i: -2147483649\n",
                          "i: 2.5\n", "i: 1e300\n", "u: -1\n", "u: 4294967296\n", "f: 1e300\n",
                          "list: [1, 3000000000]\n", "list: [0.5]\n"}) {
    const std::string e = error(bad);
    EXPECT_NE(e.find("out of range"), std::string::npos) << bad << " -> '" << e << "'";
  }
  EXPECT_NE(error("i: 2.5\n").find("option i"), std::string::npos);
  Numbers n;
  optionsFromJson(parseYaml("i: -2147483648\nu: 4294967295\nf: 3e38\nd: 1e300\nlist: [2147483647, -3]\n", "n.yaml"), n);
  EXPECT_EQ(n.i, INT32_MIN);
  EXPECT_EQ(n.u, 4294967295u);
  EXPECT_FLOAT_EQ(n.f, 3e38f);
  EXPECT_EQ(n.d, 1e300);
  EXPECT_EQ(n.list, (std::vector<int>{2147483647, -3}));
  optionsFromJson(parseYaml("i: 7.0\n", "n.yaml"), n);  // a whole number written with a point
  EXPECT_EQ(n.i, 7);
}

// Found by fuzzing (fuzz/corpus/config/regression-*): a string option that is not UTF-8 was
// accepted, and writing the configuration back (--print-config, config.yaml) then threw a JSON
// type error.
TEST(Options, TextMustBeUtf8) {
  Outer o;
  try {
    optionsFromJson(parseYaml("name: a\xe8z\n", "bad.yaml"), o);
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("bad.yaml"), std::string::npos) << m;
    EXPECT_NE(m.find("name"), std::string::npos) << m;
    EXPECT_NE(m.find("UTF-8"), std::string::npos) << m;
  }
  optionsFromJson(parseYaml("name: \"caf\xc3\xa9\"\n", "good.yaml"), o);
  EXPECT_EQ(o.name, "caf\xc3\xa9");
  EXPECT_NO_THROW(jsonToYaml(optionsToJson(o)));
}

}  // namespace
}  // namespace dsmloop
