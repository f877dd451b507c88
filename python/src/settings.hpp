/// \file
/// Settings structs (TrainingSettings, LpvSettings, qp::Settings, …) as Python classes from one
/// list of their fields: each field becomes a read-write attribute and a keyword of the
/// constructor, and fit_model()'s keywords come from the same lists. A new field of a C++
/// settings struct is one add() line here.
#pragma once

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "common.hpp"
#include "gpmpc/gp/dictionary.hpp"
#include "gpmpc/gp/training.hpp"
#include "gpmpc/moments/moments.hpp"

namespace gpmpc::python {

/// A setting's value from Python: a cast, except for types with their own spelling (a
/// MomentMethod from 'exact', 'taylor' or 'mean').
/// \throws py::type_error if `value` does not convert, py::value_error if it is not a valid
///         spelling.
template <typename T>
T from_python(const py::handle& value) {
  return value.cast<T>();
}
template <>
MomentMethod from_python<MomentMethod>(const py::handle& value);

/// The named fields of a settings struct, for attributes and keyword arguments.
template <typename Settings>
class SettingsFields {
 public:
  /// Adds field `name` (member `member`, documented by `doc`). A field of class type is
  /// returned by reference, so that `settings.qp.max_iterations = 5` changes `settings`.
  template <typename T>
  SettingsFields& add(const char* name, T Settings::*member, const char* doc = "") {
    Field f;
    f.name = name;
    f.doc = doc;
    f.set = [member, field = std::string(name)](Settings& s, const py::handle& value) {
      try {
        s.*member = from_python<T>(value);
      } catch (const py::cast_error&) {
        throw py::type_error(field + ": cannot take a value of type " +
                             std::string(py::str(value.get_type().attr("__name__"))));
      }
    };
    f.get = [member](py::object self) {
      Settings& s = self.cast<Settings&>();
      return py::cast(s.*member, py::return_value_policy::reference_internal, self);
    };
    fields_.push_back(std::move(f));
    return *this;
  }

  /// Sets field `name` of `s` from `value`; false if there is no such field.
  /// \throws py::cast_error (TypeError) if `value` does not convert.
  bool set(Settings& s, const std::string& name, const py::handle& value) const {
    for (const Field& f : fields_)
      if (name == f.name) {
        f.set(s, value);
        return true;
      }
    return false;
  }

  /// The field names, comma-separated (for messages).
  std::string names() const {
    std::string text;
    for (const Field& f : fields_) text += (text.empty() ? "" : ", ") + f.name;
    return text;
  }

  /// The attributes, the keyword constructor `Settings(**fields)` and a repr on `cls`.
  void bind(py::class_<Settings>& cls) const {
    const SettingsFields fields = *this;
    const std::string type_name = py::str(cls.attr("__name__"));
    cls.def(py::init([fields, type_name](const py::kwargs& options) {
              Settings s;
              for (const auto& [key, value] : options) {
                const std::string name = py::str(key);
                if (!fields.set(s, name, value))
                  throw py::type_error(type_name + "() got an unexpected keyword argument '" +
                                       name + "' (fields: " + fields.names() + ")");
              }
              return s;
            }),
            ("Settings with the C++ defaults, changed by keyword: " + names() + ".").c_str());
    for (const Field& f : fields_) {
      auto set = f.set;
      cls.def_property(
          f.name.c_str(), py::cpp_function(f.get),
          py::cpp_function([set](Settings& s, const py::handle& value) { set(s, value); }),
          f.doc.c_str());
    }
    cls.def("__repr__", [fields, type_name](py::object self) {
      std::string text = type_name + "(";
      for (std::size_t i = 0; i < fields.fields_.size(); ++i)
        text += (i ? ", " : "") + fields.fields_[i].name + "=" +
                std::string(py::repr(fields.fields_[i].get(self)));
      return text + ")";
    });
  }

 private:
  struct Field {
    std::string name, doc;
    std::function<void(Settings&, const py::handle&)> set;
    std::function<py::object(py::object)> get;
  };
  std::vector<Field> fields_;
};

/// The fields of TrainingSettings and DictionarySettings (fit_model's keywords).
SettingsFields<TrainingSettings> training_fields();
SettingsFields<DictionarySettings> dictionary_fields();

}  // namespace gpmpc::python
